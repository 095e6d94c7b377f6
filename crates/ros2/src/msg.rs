//! The ROS 2 messages the nodes exchange, as serde structs whose field order and types are the CDR layout
//! of the ROS 2 interface definitions (`builtin_interfaces`, `std_msgs`, `geometry_msgs`, `sensor_msgs`).
//!
//! Sequences (`T[]`) are `Vec`s (a `u32` length on the wire); fixed arrays (`float64[9]`) are Rust arrays
//! (no length on the wire): `CameraInfo`'s `k`, `r` and `p` are fixed-size, `d` is a sequence.

use serde::{Deserialize, Serialize};

/// A ROS 2 message type: its package and name (`geometry_msgs`, `TwistStamped`).
pub trait RosType {
    /// The interface package.
    const PACKAGE: &'static str;
    /// The message name.
    const NAME: &'static str;
}

macro_rules! ros_type {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosType for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/Time`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// The time of `seconds` since the epoch (rounded down to the nanosecond).
    pub fn from_seconds(seconds: f64) -> Self {
        let sec = seconds.floor();
        let nanosec = ((seconds - sec) * 1e9).floor().clamp(0.0, 999_999_999.0) as u32;
        Self { sec: sec as i32, nanosec }
    }

    /// Seconds since the epoch.
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// The wall-clock time now.
    pub fn now() -> Self {
        let d = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        Self { sec: d.as_secs() as i32, nanosec: d.subsec_nanos() }
    }
}

/// `std_msgs/Header`: the stamp and the frame the data is in.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The coordinate frame.
    pub frame_id: String,
}

/// `std_msgs/String`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}
ros_type!(StringMsg, "std_msgs", "String");

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Twist`: linear (m/s) and angular (rad/s) velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

impl Twist {
    /// The twist `(v, ω)` of a 6-vector `[vx, vy, vz, ωx, ωy, ωz]`.
    pub fn from_array(t: [f64; 6]) -> Self {
        Self { linear: Vector3 { x: t[0], y: t[1], z: t[2] }, angular: Vector3 { x: t[3], y: t[4], z: t[5] } }
    }

    /// `[vx, vy, vz, ωx, ωy, ωz]`.
    pub fn to_array(&self) -> [f64; 6] {
        let (l, a) = (&self.linear, &self.angular);
        [l.x, l.y, l.z, a.x, a.y, a.z]
    }
}

/// `geometry_msgs/TwistStamped`: a twist in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame of the twist.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}
ros_type!(TwistStamped, "geometry_msgs", "TwistStamped");

/// `sensor_msgs/Image`: an uncompressed image, rows of `step` bytes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`mono8`, `rgb8`, `bgr8`, ...).
    pub encoding: String,
    /// 1 when multi-byte values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, `step * height` bytes.
    #[serde(with = "octets")]
    pub data: Vec<u8>,
}
ros_type!(Image, "sensor_msgs", "Image");

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether the region is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`: the calibration of the camera the images come from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Image rows the calibration is for.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// Distortion model (`plumb_bob`: `d = [k1, k2, t1, t2, k3]`).
    pub distortion_model: String,
    /// Distortion coefficients (a sequence).
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major 3x3 (pixels).
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3x3.
    pub r: [f64; 9],
    /// Projection matrix of the rectified image, row-major 3x4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}
ros_type!(CameraInfo, "sensor_msgs", "CameraInfo");

/// `sensor_msgs/JointState`: joint names, positions (rad), velocities (rad/s), efforts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions, rad.
    pub position: Vec<f64>,
    /// Velocities, rad/s.
    pub velocity: Vec<f64>,
    /// Efforts (empty: not measured).
    pub effort: Vec<f64>,
}
ros_type!(JointState, "sensor_msgs", "JointState");

/// `uint8[]` as one CDR byte sequence (a length, then the bytes) read and written in one piece, instead
/// of serde's element-by-element sequence of `u8` (the same bytes on the wire, ~100x faster for images).
mod octets {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    struct Octets;

    impl<'de> Visitor<'de> for Octets {
        type Value = Vec<u8>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a byte sequence")
        }

        fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }

        fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
            let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0));
            while let Some(b) = seq.next_element()? {
                out.push(b);
            }
            Ok(out)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        d.deserialize_byte_buf(Octets)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;
    use ros2_client::dds::rustdds::serialization::{from_bytes, to_vec};

    fn f64_at(b: &[u8], at: usize) -> f64 {
        f64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    }

    #[test]
    fn twist_stamped_has_the_cdr_layout_of_the_idl() {
        // stamp (8), frame_id "g" (length 2 incl. NUL: 4 + 2), padding to 16, then 6 float64.
        let t = TwistStamped {
            header: Header { stamp: Time { sec: 7, nanosec: 9 }, frame_id: "g".into() },
            twist: Twist::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        };
        let b = to_vec::<_, LittleEndian>(&t).unwrap();
        assert_eq!(b.len(), 64);
        assert_eq!(&b[0..14], &[7, 0, 0, 0, 9, 0, 0, 0, 2, 0, 0, 0, b'g', 0]);
        assert_eq!((f64_at(&b, 16), f64_at(&b, 56)), (1.0, 6.0));
        let (back, _) = from_bytes::<TwistStamped, LittleEndian>(&b).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn camera_info_k_r_p_are_fixed_arrays_and_d_a_sequence() {
        // stamp 0..8, frame_id "c" 8..14, height 16, width 20, "plumb_bob" 24..38, d: length at 40, values
        // 48..88; k 88..160 and r 160..232 and p 232..328 without lengths; binning 328..336; roi 336..353.
        let mut c = CameraInfo {
            header: Header { stamp: Time::default(), frame_id: "c".into() },
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![0.1, 0.2, 0.3, 0.4, 0.5],
            ..Default::default()
        };
        c.k[0] = 800.0;
        c.r[0] = 1.0;
        c.p[11] = 2.0;
        c.roi.do_rectify = true;
        let b = to_vec::<_, LittleEndian>(&c).unwrap();
        assert_eq!(b.len(), 353);
        assert_eq!(u32::from_le_bytes(b[40..44].try_into().unwrap()), 5);
        assert_eq!((f64_at(&b, 48), f64_at(&b, 80)), (0.1, 0.5));
        assert_eq!((f64_at(&b, 88), f64_at(&b, 160), f64_at(&b, 320)), (800.0, 1.0, 2.0));
        assert_eq!(b[352], 1);
        let (back, _) = from_bytes::<CameraInfo, LittleEndian>(&b).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn image_data_is_one_octet_sequence() {
        let img = Image {
            header: Header::default(),
            height: 1,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![10, 20, 30],
        };
        let b = to_vec::<_, LittleEndian>(&img).unwrap();
        // stamp 8, frame_id "" (4 + 1) -> 13, height at 16, width 20, "mono8" (4 + 6) 24..34, is_bigendian 34,
        // step at 36, data length at 40, bytes 44..47.
        assert_eq!(b.len(), 47);
        assert_eq!(&b[40..47], &[3, 0, 0, 0, 10, 20, 30]);
        let (back, _) = from_bytes::<Image, LittleEndian>(&b).unwrap();
        assert_eq!(back, img);
    }

    #[test]
    fn time_round_trips_through_seconds() {
        let t = Time::from_seconds(1_700_000_000.25);
        assert_eq!((t.sec, t.nanosec), (1_700_000_000, 250_000_000));
        assert!((t.seconds() - 1_700_000_000.25).abs() < 1e-6);
    }
}
