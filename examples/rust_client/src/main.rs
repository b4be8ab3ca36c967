//! A robot-side program in Rust: publishes camera frames (foxglove.RawImage, mono16) and a body
//! pose (foxglove.PoseInFrame) on the keys a free-running vision block listens to, and prints
//! every command (hector.Tensor: [forward m/s, turn rad/s]) it sends back.
//!
//! Usage: hector-camera-client ENDPOINT CAMERA_KEY POSE_KEY COMMAND_KEY [FRAMES]
//! The messages are written with prost from the fields of components/sdk/wire/hector.proto and the
//! Foxglove schemas (docs/protocol.md); no code generation step is needed.

use std::time::Duration;

use prost::Message;

#[derive(Clone, PartialEq, Message)]
struct Timestamp {
    #[prost(int64, tag = "1")]
    seconds: i64,
    #[prost(int32, tag = "2")]
    nanos: i32,
}

/// foxglove.RawImage
#[derive(Clone, PartialEq, Message)]
struct RawImage {
    #[prost(message, optional, tag = "1")]
    timestamp: Option<Timestamp>,
    #[prost(string, tag = "7")]
    frame_id: String,
    #[prost(fixed32, tag = "2")]
    width: u32,
    #[prost(fixed32, tag = "3")]
    height: u32,
    #[prost(string, tag = "4")]
    encoding: String,
    #[prost(fixed32, tag = "5")]
    step: u32,
    #[prost(bytes = "vec", tag = "6")]
    data: Vec<u8>,
}

#[derive(Clone, PartialEq, Message)]
struct Vector3 {
    #[prost(double, tag = "1")]
    x: f64,
    #[prost(double, tag = "2")]
    y: f64,
    #[prost(double, tag = "3")]
    z: f64,
}

#[derive(Clone, PartialEq, Message)]
struct Quaternion {
    #[prost(double, tag = "1")]
    x: f64,
    #[prost(double, tag = "2")]
    y: f64,
    #[prost(double, tag = "3")]
    z: f64,
    #[prost(double, tag = "4")]
    w: f64,
}

#[derive(Clone, PartialEq, Message)]
struct Pose {
    #[prost(message, optional, tag = "1")]
    position: Option<Vector3>,
    #[prost(message, optional, tag = "2")]
    orientation: Option<Quaternion>,
}

/// foxglove.PoseInFrame
#[derive(Clone, PartialEq, Message)]
struct PoseInFrame {
    #[prost(message, optional, tag = "1")]
    timestamp: Option<Timestamp>,
    #[prost(string, tag = "2")]
    frame_id: String,
    #[prost(message, optional, tag = "3")]
    pose: Option<Pose>,
}

/// hector.Tensor
#[derive(Clone, PartialEq, Message)]
struct Tensor {
    #[prost(int64, tag = "1")]
    timestamp_ns: i64,
    #[prost(string, tag = "2")]
    dtype: String,
    #[prost(uint32, repeated, tag = "3")]
    shape: Vec<u32>,
    #[prost(double, repeated, tag = "4")]
    values: Vec<f64>,
    #[prost(bytes = "vec", tag = "5")]
    data: Vec<u8>,
}

fn stamp(t_ns: i64) -> Option<Timestamp> {
    Some(Timestamp { seconds: t_ns / 1_000_000_000, nanos: (t_ns % 1_000_000_000) as i32 })
}

/// A 400 x 400 10-bit test pattern (a hashed texture), shifted `shift` pixels to the right.
fn frame(shift: usize) -> Vec<u8> {
    let mut data = Vec::with_capacity(400 * 400 * 2);
    for row in 0..400usize {
        for column in 0..400usize {
            let x = (column + 400 - shift % 400) % 400;
            let h = ((x / 3) as u32).wrapping_mul(2654435761) ^ ((row / 3) as u32).wrapping_mul(40503);
            let value = 100 + (h >> 7) % 800; // 100..900 counts
            data.extend_from_slice(&(value as u16).to_le_bytes());
        }
    }
    data
}

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 5 {
        eprintln!("usage: {} ENDPOINT CAMERA_KEY POSE_KEY COMMAND_KEY [FRAMES]", args[0]);
        std::process::exit(2);
    }
    let (endpoint, camera_key, pose_key, command_key) = (&args[1], &args[2], &args[3], &args[4]);
    let frames: usize = args.get(5).and_then(|f| f.parse().ok()).unwrap_or(40);

    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"").unwrap();
    config.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    config.insert_json5("listen/endpoints", "[\"tcp/127.0.0.1:0\"]").unwrap();
    config.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let session = zenoh::open(config).await.expect("open a zenoh session");

    let commands = session.declare_subscriber(command_key.as_str()).await.unwrap();
    let camera = session.declare_publisher(camera_key.as_str()).await.unwrap();
    let poses = session.declare_publisher(pose_key.as_str()).await.unwrap();
    // wait until the vision block's subscribers are known (bounded)
    for _ in 0..200 {
        let camera_ok = camera.matching_status().await.map(|s| s.matching()).unwrap_or(false);
        let pose_ok = poses.matching_status().await.map(|s| s.matching()).unwrap_or(false);
        if camera_ok && pose_ok {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let pose = PoseInFrame {
        timestamp: stamp(0),
        frame_id: "world".into(),
        pose: Some(Pose {
            position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.3 }),
            orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
        }),
    };
    poses.put(pose.encode_to_vec()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;

    for k in 0..frames {
        let t_ns = 1_000_000_000 + (k as i64) * 50_000_000;
        let image = RawImage {
            timestamp: stamp(t_ns),
            frame_id: "camera".into(),
            width: 400,
            height: 400,
            encoding: "mono16".into(),
            step: 800,
            data: frame(k),
        };
        camera.put(image.encode_to_vec()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let mut received = 0;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while received < frames {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        match tokio::time::timeout(left, commands.recv_async()).await {
            Ok(Ok(sample)) => {
                let tensor = Tensor::decode(sample.payload().to_bytes().as_ref()).expect("a Tensor");
                println!(
                    "command t={} ns forward={} m/s turn={} rad/s",
                    tensor.timestamp_ns, tensor.values[0], tensor.values[1]
                );
                received += 1;
            }
            _ => break,
        }
    }
    println!("{received} commands for {frames} frames");
    session.close().await.unwrap();
}
