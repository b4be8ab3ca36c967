from components.renderer.component import Renderer
from components.sdk.runner import serve_main

if __name__ == "__main__":
    serve_main(Renderer)
