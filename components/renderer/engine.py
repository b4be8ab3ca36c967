"""OpenGL 3.3 fisheye renderer (moderngl, headless EGL): cube-map atlas pass + fisheye pass.

Frame of one call to :meth:`FisheyeEngine.render`:

1. **cube pass**: for each cube face the lens needs (:mod:`components.renderer.cubemap`), set
   the viewport to that face's atlas region and draw every batch (one draw call per batch and
   face) with depth testing into an atlas of two R32F attachments: surface intensity [10-bit
   units] (mip-mapped, trilinear + anisotropic texture filtering) and distance camera -> surface
   point [m]. Cylinders are exact: the back faces of a bounding box ray-cast the cylinder.
2. **fisheye pass**: every image pixel has a precomputed atlas coordinate (its direction from
   :class:`components.lens.EquisolidLens`); the intensity is sampled bilinearly and rounded to
   10 bits, the distance taken at the nearest texel. Pixels outside the image circle are 0.
   ``"gl"``: a full-screen shader pass into R16UI + R32F targets, then read back (image order).
   ``"cpu"``: read the two atlas attachments back and ``cv2.remap`` them with the same
   coordinates; on Mesa llvmpipe this is ~4x faster than the shader pass (measured), on a GPU
   the shader pass is used.

Surfaces are unlit (emissive), as textured surfaces without lights in Panda3D are. Where no
surface lies within the far plane the intensity is ``sky_intensity`` and the distance 0.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass

import numpy as np

from components.lens import EquisolidLens
from components.renderer.cubemap import CubeAtlas, plan_cube_atlas
from components.renderer.scene import Scene
from components.world import quaternion_matrix

INSTALL_HINT = (
    "install a headless OpenGL (EGL) stack; on Debian/Ubuntu: "
    "sudo apt-get install libegl1 libgl1-mesa-dri libegl-mesa0 libgbm1 "
    "(Mesa llvmpipe renders on the CPU; on a GPU machine the vendor's EGL driver is used), "
    "and pip install moderngl"
)


class GLUnavailableError(RuntimeError):
    """No usable OpenGL 3.3 context could be created; the message says what to install."""


def create_context(device_index: int = 0, libegl: str = ""):
    """A standalone OpenGL >= 3.3 core context through EGL (no display needed).

    ``device_index`` picks the EGL device (0 = first; ``GLCONTEXT_DEVICE_INDEX`` overrides when
    0), ``libegl`` the EGL library to load ('' = the system's libEGL.so.1).
    """
    try:
        import moderngl
    except ImportError as error:
        raise GLUnavailableError(f"moderngl is not importable ({error}); {INSTALL_HINT}") from None
    settings: dict = {"backend": "egl", "require": 330}
    if device_index:
        settings["device_index"] = int(device_index)
    if libegl:
        settings["libegl"] = libegl
    try:
        return moderngl.create_standalone_context(**settings)
    except Exception as error:  # glcontext raises bare Exception for a missing library/device
        raise GLUnavailableError(
            f"cannot create a headless OpenGL 3.3 context via EGL ({error}); {INSTALL_HINT}"
        ) from None


# Every cube-pass shader starts with _HEADER. With viewport arrays (one instance per cube
# face, gl_ViewportIndex = face) the whole pass is one draw call per batch; without them the
# engine draws each face separately and sets `face_override`.
_HEADER = """
#version 330
#define FACES %(faces)d
#if %(viewport_index)d
#extension GL_ARB_shader_viewport_layer_array : require
#endif
layout(std140) uniform Frame {
    mat4 face_mvp[FACES];  // face projection * (world -> face eye rotation), camera-relative
    vec4 camera;           // camera position, world frame [m]
};
uniform int face_override;  // >= 0: draw this face only (no viewport arrays)
uniform float intensity_scale;  // 1023: texture [0, 1] -> 10-bit units
"""

_FACE_SELECT = """
int select_face() {
    int face = face_override >= 0 ? face_override : gl_InstanceID;
#if %(viewport_index)d
    gl_ViewportIndex = face;
#endif
    return face;
}
"""

_UV_VERTEX = """
in vec3 in_position;   // world frame [m]
in vec2 in_texcoord;   // normalised texture coordinates
in float in_layer;
out vec2 v_texcoord;
flat out float v_layer;
out vec3 v_relative;
void main() {
    int face = select_face();
    v_relative = in_position - camera.xyz;
    v_texcoord = in_texcoord;
    v_layer = in_layer;
    gl_Position = face_mvp[face] * vec4(v_relative, 1.0);
}
"""

_UV_FRAGMENT = """
uniform sampler2DArray surface;
in vec2 v_texcoord;
flat in float v_layer;
in vec3 v_relative;
layout(location = 0) out float intensity;
layout(location = 1) out float distance;
void main() {
    intensity = texture(surface, vec3(v_texcoord, v_layer)).r * intensity_scale;
    distance = length(v_relative);
}
"""

_CYLINDER_VERTEX = """
in vec3 in_position;   // corner of the prism around the cylinder, world [m]
in vec4 in_cylinder;   // centre x, y, radius, height [m]
in vec2 in_texture;    // layer, texture v extent [m] (height + radius when it has a cap)
out vec3 v_relative;
flat out vec4 v_cylinder;
flat out vec2 v_texture;
flat out float v_facing;  // azimuth of the camera around the axis / (2 pi)
flat out int v_face;
void main() {
    v_face = select_face();
    v_relative = in_position - camera.xyz;
    v_facing = atan(camera.y - in_cylinder.y, camera.x - in_cylinder.x) * 0.15915494309189535;
    v_cylinder = in_cylinder;
    v_texture = in_texture;
    gl_Position = face_mvp[v_face] * vec4(v_relative, 1.0);
}
"""

# Exact ray-cast of a vertical cylinder (side, optional top cap) on the back faces of its
# bounding prism. The ray is camera + t * v_relative; the back face is at t = 1.
_CYLINDER_FRAGMENT = """
uniform sampler2DArray surface;
in vec3 v_relative;
flat in vec4 v_cylinder;
flat in vec2 v_texture;
flat in float v_facing;
flat in int v_face;
layout(location = 0) out float intensity;
layout(location = 1) out float distance;
void main() {
    vec3 ray = v_relative;
    vec2 o = camera.xy - v_cylinder.xy;
    float r = v_cylinder.z;
    float h = v_cylinder.w;
    float a = max(dot(ray.xy, ray.xy), 1e-12);
    float b = dot(o, ray.xy);
    float disc = b * b - a * (dot(o, o) - r * r);
    // a missing ray takes its closest approach, so texture derivatives stay smooth at the rim
    float s = sqrt(max(disc, 0.0));
    float t_near = (-b - s) / a;
    float t = t_near > 0.0 ? t_near : (-b + s) / a;  // far root: camera inside the cylinder
    float z = camera.z + t * ray.z;
    bool hit = disc >= 0.0 && t > 0.0 && z >= 0.0 && z <= h;
    bool on_cap = false;
    if (v_texture.y > h && ray.z != 0.0) {
        float tc = (h - camera.z) / ray.z;
        vec2 p = o + tc * ray.xy;
        if (tc > 0.0 && dot(p, p) <= r * r && (!hit || tc < t)) {
            t = tc;
            hit = true;
            on_cap = true;
        }
    }
    vec3 relative = t * ray;
    vec2 q = o + relative.xy;
    // u = angle / (2 pi), unwrapped around the camera's own azimuth so that its jump by 1 lies
    // on the far side of the cylinder (hidden): implicit derivatives then stay continuous
    float u = v_facing + fract(atan(q.y, q.x) * 0.15915494309189535 - v_facing + 0.5) - 0.5;
    float v = on_cap ? (h + r - length(q)) / v_texture.y : (camera.z + relative.z) / v_texture.y;
    float c = texture(surface, vec3(u, v, v_texture.x)).r;  // before discard: uniform control flow
    if (!hit || t > 1.0) {
        discard;
    }
    intensity = c * intensity_scale;
    distance = length(relative);
    vec4 clip = face_mvp[v_face] * vec4(relative, 1.0);
    gl_FragDepth = 0.5 * clip.z / clip.w + 0.5;
}
"""

_TRIPLANAR_VERTEX = """
in vec3 in_position;
in vec3 in_normal;
out vec3 v_world;
flat out vec3 v_normal;
out vec3 v_relative;
void main() {
    int face = select_face();
    v_relative = in_position - camera.xyz;
    v_world = in_position;
    v_normal = in_normal;
    gl_Position = face_mvp[face] * vec4(v_relative, 1.0);
}
"""

_TRIPLANAR_FRAGMENT = """
uniform sampler2DArray surface;
uniform float inverse_period;   // 1 / tile period [1/m]
in vec3 v_world;
flat in vec3 v_normal;
in vec3 v_relative;
layout(location = 0) out float intensity;
layout(location = 1) out float distance;
void main() {
    vec3 w = pow(abs(v_normal), vec3(4.0));
    w /= max(w.x + w.y + w.z, 1e-6);
    vec3 p = v_world * inverse_period;
    float c = w.x * texture(surface, vec3(p.yz, 0.0)).r
            + w.y * texture(surface, vec3(p.xz, 0.0)).r
            + w.z * texture(surface, vec3(p.xy, 0.0)).r;
    intensity = c * intensity_scale;
    distance = length(v_relative);
}
"""

_PROGRAMS = {
    "uv": (_UV_VERTEX, _UV_FRAGMENT),
    "cylinder": (_CYLINDER_VERTEX, _CYLINDER_FRAGMENT),
    "triplanar": (_TRIPLANAR_VERTEX, _TRIPLANAR_FRAGMENT),
}

_FISHEYE_VERTEX = """
#version 330
void main() {
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
"""

_FISHEYE_FRAGMENT = """
#version 330
uniform sampler2D atlas_intensity;  // R32F [10-bit units], bilinear
uniform sampler2D atlas_distance;   // R32F [m], nearest texel
uniform sampler2D lookup;   // RGBA32F per image pixel: atlas u, v, inside, face
layout(location = 0) out uint image;
layout(location = 1) out float distance;
void main() {
    vec4 entry = texelFetch(lookup, ivec2(gl_FragCoord.xy), 0);
    if (entry.z < 0.5) {
        image = 0u;
        distance = 0.0;
        return;
    }
    float intensity = textureLod(atlas_intensity, entry.xy, 0.0).r;
    distance = textureLod(atlas_distance, entry.xy, 0.0).r;
    image = uint(clamp(intensity, 0.0, 1023.0) + 0.5);
}
"""

FISHEYE_PASSES = ("auto", "gl", "cpu")
_FLOAT_P = ctypes.POINTER(ctypes.c_float)


@dataclass(frozen=True)
class EngineOptions:
    """Rendering settings.

    ``face_px``: texels across a full cube face (the atlas has face_px / 2 texels per tangent
    unit). ``near_m``, ``max_distance_m`` [m]: clip range (every surface closer than
    max_distance is drawn). ``anisotropy``: texture anisotropic filtering (1 = trilinear only,
    0 = automatic: 16 on a GPU, 1 on a software rasteriser).
    ``sky_intensity`` [0..1] where no surface is hit. ``fisheye_pass``: ``"gl"`` (a shader pass),
    ``"cpu"`` (read back the atlas, ``cv2.remap``), ``"auto"`` (cpu on a software rasteriser,
    where it is faster, gl otherwise); both sample the same atlas the same way.
    ``viewport_arrays``: draw all faces in one instanced call per batch where the driver has
    GL_ARB_viewport_array + GL_ARB_shader_viewport_layer_array (else one call per face).
    ``mipmaps``: False samples surface textures bilinearly from the full-resolution level only
    (aliases; for diagnostics and the aliasing test).
    """

    face_px: int = 192
    near_m: float = 0.02
    max_distance_m: float = 1000.0
    anisotropy: float = 0.0
    sky_intensity: float = 0.5
    fisheye_pass: str = "auto"
    viewport_arrays: bool = True
    mipmaps: bool = True


@dataclass
class FrameTimings:
    """Seconds per pass of the last profiled frame (wall clock, GL work finished in each).

    ``cube_s``: cube-map atlas pass; ``fisheye_s``: fisheye resampling (GL pass, or cv2.remap);
    ``readback_s``: GPU -> numpy copies (image and distance, or the atlas for the cpu pass).
    """

    cube_s: float = 0.0
    fisheye_s: float = 0.0
    readback_s: float = 0.0


_LAYOUTS = {
    "uv": ("3f 2f 1f", ("in_position", "in_texcoord", "in_layer")),
    "cylinder": ("3f 4f 2f", ("in_position", "in_cylinder", "in_texture")),
    "triplanar": ("3f 3f", ("in_position", "in_normal")),
}


@dataclass
class _Draw:
    program: object
    vao: object
    vbo: object
    texture: object
    cull_front: bool


class _Submitted:
    """A frame handed to the GL driver and not yet read back (:meth:`FisheyeEngine.submit`)."""

    __slots__ = ()


class FisheyeEngine:
    """Owns the GL context, the scene's GPU objects and the render passes."""

    def __init__(
        self,
        lens: EquisolidLens,
        scene: Scene,
        options: EngineOptions,
        device_index: int = 0,
        libegl: str = "",
    ):

        if options.fisheye_pass not in FISHEYE_PASSES:
            raise ValueError(f"fisheye_pass must be one of {FISHEYE_PASSES}")
        self.lens = lens
        self.options = options
        self._open_frame: _Submitted | None = None  # submitted, not finished yet
        self.ctx = create_context(device_index, libegl)
        self._gl_objects: list = []
        self._draws: list[_Draw] = []
        try:
            with self.ctx:
                self._build(scene, libegl)
        except BaseException:
            self.release()
            raise

    def _build(self, scene: Scene, libegl: str) -> None:
        import moderngl

        ctx, lens, options = self.ctx, self.lens, self.options
        software = any(n in self.renderer_name.lower() for n in ("llvmpipe", "softpipe", "swr"))
        mode = options.fisheye_pass
        self.fisheye_mode = ("cpu" if software else "gl") if mode == "auto" else mode
        # llvmpipe's anisotropic filtering triples the cube pass (measured): trilinear there
        self.anisotropy = options.anisotropy or (1.0 if software else 16.0)

        self.atlas_plan: CubeAtlas = plan_cube_atlas(lens, options.face_px)
        far = options.max_distance_m * math.sqrt(3.0)
        face_matrices = []
        for face in self.atlas_plan.faces:
            rotation = np.eye(4)
            rotation[:3, :3] = face.rotation
            face_matrices.append(face.projection(options.near_m, far) @ rotation)
        self._face_matrices = np.array(face_matrices)
        self._view = np.eye(4)

        width, height = self.atlas_plan.size
        self.atlas_intensity = ctx.texture((width, height), 1, dtype="f4")
        self.atlas_intensity.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.atlas_distance = ctx.texture((width, height), 1, dtype="f4")
        self.atlas_distance.filter = (moderngl.NEAREST, moderngl.NEAREST)
        for texture in (self.atlas_intensity, self.atlas_distance):
            texture.repeat_x = texture.repeat_y = False
        self._atlas_depth = ctx.depth_renderbuffer((width, height))
        self.atlas_fbo = ctx.framebuffer(
            [self.atlas_intensity, self.atlas_distance], self._atlas_depth
        )
        # moderngl clears every colour attachment with one colour: clear them one by one
        self._clear_intensity_fbo = ctx.framebuffer([self.atlas_intensity], self._atlas_depth)
        self._clear_distance_fbo = ctx.framebuffer([self.atlas_distance])
        self._sky = float(options.sky_intensity) * 1023.0
        self._gl_objects += [
            self._atlas_depth,
            self.atlas_fbo,
            self._clear_intensity_fbo,
            self._clear_distance_fbo,
            self.atlas_intensity,
            self.atlas_distance,
        ]

        lookup = self.atlas_plan.lookup
        if self.fisheye_mode == "gl":
            self._setup_gl_fisheye(lookup)
        else:
            self._setup_cpu_fisheye(lookup)

        faces = len(self.atlas_plan.faces)
        wanted = {"GL_ARB_shader_viewport_layer_array", "GL_ARB_viewport_array"}
        self.viewport_arrays = (
            options.viewport_arrays
            and wanted <= set(ctx.extensions)
            and self._bind_viewport_array(libegl)
        )
        defines = {"faces": faces, "viewport_index": int(self.viewport_arrays)}
        header = _HEADER % defines
        select = _FACE_SELECT % defines
        self._programs = {
            kind: ctx.program(vertex_shader=header + select + vs, fragment_shader=header + fs)
            for kind, (vs, fs) in _PROGRAMS.items()
        }
        # std140: mat4 face_mvp[FACES] then vec4 camera
        self._frame_data = np.zeros(16 * faces + 4, dtype=np.float32)
        self._frame_ubo = ctx.buffer(reserve=self._frame_data.nbytes)
        self._gl_objects.append(self._frame_ubo)
        for program in self._programs.values():
            program["Frame"].binding = 0
            program["face_override"].value = -1 if self.viewport_arrays else 0
        rects = np.array([face.rect for face in self.atlas_plan.faces], dtype=np.float32)
        self._viewports = np.ascontiguousarray(rects)
        self._gl_objects += list(self._programs.values())
        for batch in scene.batches:
            program = self._programs[batch.kind]
            if batch.kind == "triplanar":
                program["inverse_period"].value = 1.0 / batch.period_m
            layout, attributes = _LAYOUTS[batch.kind]
            vbo = ctx.buffer(np.ascontiguousarray(batch.vertices, dtype="f4").tobytes())
            vao = ctx.vertex_array(program, [(vbo, layout, *attributes)])
            layers, tex_height, tex_width = batch.layers.shape
            texture = ctx.texture_array(
                (tex_width, tex_height, layers), 1, batch.layers.tobytes(), dtype="nu2"
            )
            texture.repeat_x = batch.repeat_u
            texture.repeat_y = batch.repeat_v
            if options.mipmaps:
                texture.build_mipmaps()
                texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
                texture.anisotropy = float(self.anisotropy)
            else:
                texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._draws.append(_Draw(program, vao, vbo, texture, batch.kind == "cylinder"))
            self._gl_objects += [vao, vbo, texture]
        self._used_programs = [
            p for p in self._programs.values() if any(d.program is p for d in self._draws)
        ]
        for program in self._used_programs:
            program["surface"].value = 0
            program["intensity_scale"].value = 1023.0
        self.timings = FrameTimings()

    def _bind_viewport_array(self, libegl: str) -> bool:
        """Find glViewportArrayv (moderngl does not wrap it); False if it is unavailable."""
        try:
            egl = ctypes.CDLL(libegl or "libEGL.so.1")
            get = egl.eglGetProcAddress
            get.restype = ctypes.c_void_p
            get.argtypes = [ctypes.c_char_p]
            address = get(b"glViewportArrayv")
        except (OSError, AttributeError):
            return False
        if not address:
            return False
        prototype = ctypes.CFUNCTYPE(
            None, ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_float)
        )
        self._gl_viewport_array = prototype(address)
        return True

    def _setup_gl_fisheye(self, lookup: np.ndarray) -> None:
        import moderngl

        ctx, lens = self.ctx, self.lens
        self.lookup = ctx.texture((lens.width, lens.height), 4, lookup.tobytes(), dtype="f4")
        self.lookup.filter = (moderngl.NEAREST, moderngl.NEAREST)
        image_texture = ctx.texture((lens.width, lens.height), 1, dtype="u2")
        distance_texture = ctx.texture((lens.width, lens.height), 1, dtype="f4")
        self.fisheye_fbo = ctx.framebuffer([image_texture, distance_texture])
        program = ctx.program(vertex_shader=_FISHEYE_VERTEX, fragment_shader=_FISHEYE_FRAGMENT)
        program["atlas_intensity"].value = 0
        program["atlas_distance"].value = 1
        program["lookup"].value = 2
        self._fisheye_vao = ctx.vertex_array(program, [])
        self._gl_objects += [
            self._fisheye_vao,
            program,
            self.fisheye_fbo,
            image_texture,
            distance_texture,
            self.lookup,
        ]

    def _setup_cpu_fisheye(self, lookup: np.ndarray) -> None:
        width, height = self.atlas_plan.size
        inside = lookup[..., 2] > 0.5
        # cv2 pixel centres are at integer coordinates, GL texel centres at +0.5; pixels outside
        # the image circle map far outside the atlas, where the constant border (0) applies
        self._map_x = np.where(inside, lookup[..., 0] * width - 0.5, -16.0).astype(np.float32)
        self._map_y = np.where(inside, lookup[..., 1] * height - 0.5, -16.0).astype(np.float32)
        self._intensity_buffer = np.empty((height, width), dtype=np.float32)
        self._distance_buffer = np.empty((height, width), dtype=np.float32)

    # ------------------------------------------------------------------------------ frame
    def render(
        self, position: np.ndarray, quaternion: np.ndarray, profile: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Image (height, width) uint16 [10-bit] and distance (height, width) float32 [m] seen
        from camera ``position`` (3,) [m] with orientation ``quaternion`` (qx, qy, qz, qw),
        both in the world frame; camera frame x forward, y left, z up."""
        if not profile:
            return self.finish(self.submit(position, quaternion))
        with self.ctx:  # make this engine's context current (several engines may coexist)
            return self._render(position, quaternion, profile)

    def submit(self, position: np.ndarray, quaternion: np.ndarray) -> _Submitted:
        """Start a frame (arguments as :meth:`render`): the draw calls are handed to the GL
        driver, which works on them on its own threads (llvmpipe) or the GPU while the caller
        does other work; :meth:`finish` waits for them and returns what :meth:`render` would.
        One frame at a time: a frame is finished before the next is submitted."""
        if self._open_frame is not None:
            raise RuntimeError("the frame submitted before is not finished yet")
        with self.ctx:  # leaving the context flushes the commands to the driver
            self._cube_pass(position, quaternion)
            if self.fisheye_mode == "gl":
                self._gl_fisheye_pass()
        self._open_frame = _Submitted()
        return self._open_frame

    def finish(self, frame: _Submitted) -> tuple[np.ndarray, np.ndarray]:
        """The image and distance of a :meth:`submit`-ted frame (see :meth:`render`)."""
        if frame is not self._open_frame:
            raise RuntimeError("this frame was finished already")
        self._open_frame = None
        with self.ctx:
            if self.fisheye_mode == "gl":
                return self._gl_readback()
            self.atlas_intensity.read_into(self._intensity_buffer)
            self.atlas_distance.read_into(self._distance_buffer)
            return self._cpu_fisheye()

    def _render(
        self, position: np.ndarray, quaternion: np.ndarray, profile: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        clock = time.perf_counter
        start = clock() if profile else 0.0
        self._cube_pass(position, quaternion)
        if profile:
            self.ctx.finish()
        cube_done = clock() if profile else 0.0
        if self.fisheye_mode == "gl":
            self._gl_fisheye_pass()
            if profile:
                self.ctx.finish()
            fisheye_done = clock() if profile else 0.0
            image, distance = self._gl_readback()
            read_s = clock() - fisheye_done if profile else 0.0
            fisheye_s = fisheye_done - cube_done
        else:
            self.atlas_intensity.read_into(self._intensity_buffer)
            self.atlas_distance.read_into(self._distance_buffer)
            read_done = clock() if profile else 0.0
            image, distance = self._cpu_fisheye()
            fisheye_s = clock() - read_done if profile else 0.0
            read_s = read_done - cube_done
        if profile:
            self.timings = FrameTimings(cube_done - start, fisheye_s, read_s)
        return image, distance

    def _cube_pass(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        import moderngl

        ctx = self.ctx
        self._view[:3, :3] = quaternion_matrix(quaternion).T  # world -> camera
        faces = len(self.atlas_plan.faces)
        # GLSL matrices are column-major: write each transposed
        mvps = np.matmul(self._face_matrices, self._view).transpose(0, 2, 1)
        self._frame_data[: 16 * faces] = mvps.reshape(-1)
        self._frame_data[16 * faces : 16 * faces + 3] = position[:3]
        self._frame_ubo.write(self._frame_data)
        self._frame_ubo.bind_to_uniform_block(0)
        ctx.enable(moderngl.DEPTH_TEST)
        full = (0, 0) + self.atlas_plan.size
        self._clear_intensity_fbo.clear(self._sky, 0.0, 0.0, 0.0, depth=1.0, viewport=full)
        self._clear_distance_fbo.clear(0.0, 0.0, 0.0, 0.0, viewport=full)
        self.atlas_fbo.use()
        ctx.cull_face = "front"
        if self.viewport_arrays:
            # after use(): glViewport resets every viewport
            self._gl_viewport_array(0, faces, self._viewports.ctypes.data_as(_FLOAT_P))
            for draw in self._draws:
                self._set_culling(draw)
                draw.texture.use(0)
                draw.vao.render(moderngl.TRIANGLES, instances=faces)
        else:
            for index, face in enumerate(self.atlas_plan.faces):
                self.atlas_fbo.viewport = face.rect
                for program in self._used_programs:
                    program["face_override"].value = index
                for draw in self._draws:
                    self._set_culling(draw)
                    draw.texture.use(0)
                    draw.vao.render(moderngl.TRIANGLES)
        ctx.disable(moderngl.CULL_FACE)

    def _set_culling(self, draw: _Draw) -> None:
        import moderngl

        # cylinders ray-cast on the back faces of their prisms; the rest is drawn two-sided
        if draw.cull_front:
            self.ctx.enable(moderngl.CULL_FACE)
        else:
            self.ctx.disable(moderngl.CULL_FACE)

    def _gl_fisheye_pass(self) -> None:
        import moderngl

        self.ctx.disable(moderngl.DEPTH_TEST)
        self.fisheye_fbo.use()
        self.atlas_intensity.use(0)
        self.atlas_distance.use(1)
        self.lookup.use(2)
        self._fisheye_vao.render(moderngl.TRIANGLES, vertices=3)

    def _gl_readback(self) -> tuple[np.ndarray, np.ndarray]:
        image = np.empty((self.lens.height, self.lens.width), dtype=np.uint16)
        distance = np.empty((self.lens.height, self.lens.width), dtype=np.float32)
        self.fisheye_fbo.read_into(image, components=1, attachment=0, dtype="u2")
        self.fisheye_fbo.read_into(distance, components=1, attachment=1, dtype="f4")
        return image, distance

    def _cpu_fisheye(self) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        maps = (self._map_x, self._map_y)
        border = cv2.BORDER_CONSTANT
        intensity = cv2.remap(self._intensity_buffer, *maps, cv2.INTER_LINEAR, borderMode=border)
        np.clip(intensity, 0.0, 1023.0, out=intensity)
        intensity += 0.5
        image = intensity.astype(np.uint16)  # truncation of x + 0.5 = rounding, as in the shader
        distance = cv2.remap(self._distance_buffer, *maps, cv2.INTER_NEAREST, borderMode=border)
        return image, distance

    def read_atlas(self) -> tuple[np.ndarray, np.ndarray]:
        """The last cube-pass atlas: intensity [10-bit units] and distance [m], each (height,
        width) float32, row 0 = atlas row 0 (GL convention)."""
        width, height = self.atlas_plan.size
        out = []
        with self.ctx:
            for texture in (self.atlas_intensity, self.atlas_distance):
                data = texture.read()
                out.append(np.frombuffer(data, dtype=np.float32).reshape(height, width))
        return out[0].copy(), out[1].copy()

    @property
    def renderer_name(self) -> str:
        return str(self.ctx.info.get("GL_RENDERER", "unknown"))

    def release(self) -> None:
        """Free every GL object and the context (idempotent)."""
        ctx = getattr(self, "ctx", None)
        if ctx is None:
            return
        with ctx:
            for obj in reversed(self._gl_objects):
                obj.release()
        self._gl_objects = []
        self._draws = []
        ctx.release()
        self.ctx = None
