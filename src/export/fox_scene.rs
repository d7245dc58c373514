//! The Foxglove export's scene and transform messages as typed values (issue 30). They were
//! `serde_json::Value` trees: a map allocation per point and per field, most of the export's
//! time. serde_json writes a `Value`'s map keys in sorted order, so each struct here declares its
//! fields in that order and serialises to the same bytes as the tree did; [`Json`] writes those
//! bytes by hand (the unit test compares the two on edge values; the whole of a 200-episode
//! export was compared once, message by message, with the build before).

use serde::Serialize;

/// An empty list (the schema's required lists that uwhunt leaves empty).
type Empty = [u8; 0];

#[derive(Serialize, Clone, Copy)]
pub struct Time {
    pub nsec: u64,
    pub sec: u64,
}

pub fn time(t_ns: u64) -> Time {
    Time {
        nsec: t_ns % 1_000_000_000,
        sec: t_ns / 1_000_000_000,
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

pub fn vec3(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3 { x, y, z }
}

#[derive(Serialize, Clone, Copy)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A rotation by `psi_rad` about z.
pub fn quat_z(psi_rad: f64) -> Quat {
    Quat {
        w: libm::cos(psi_rad / 2.0),
        x: 0.0,
        y: 0.0,
        z: libm::sin(psi_rad / 2.0),
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Pose {
    pub orientation: Quat,
    pub position: Vec3,
}

/// At (x, y), unrotated (the rotation of 0 computed as `quat_z` does).
pub fn pose(x: f64, y: f64) -> Pose {
    Pose {
        orientation: quat_z(0.0),
        position: vec3(x, y, 0.0),
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Rgba {
    pub a: f64,
    pub b: f64,
    pub g: f64,
    pub r: f64,
}

pub fn rgba([r, g, b]: [u8; 3]) -> Rgba {
    let c = |v: u8| f64::from(v) / 255.0;
    Rgba {
        a: 1.0,
        b: c(b),
        g: c(g),
        r: c(r),
    }
}

/// A line primitive (`type` 0 strip, 1 loop, 2 list: `foxglove.LineType`).
#[derive(Serialize)]
pub struct Line {
    pub color: Rgba,
    pub colors: Empty,
    pub indices: Empty,
    pub points: Vec<Vec3>,
    pub pose: Pose,
    pub scale_invariant: bool,
    pub thickness: f64,
    #[serde(rename = "type")]
    pub kind: u8,
}

/// A line primitive through `points`.
pub fn line(kind: u8, points: &[(f64, f64)], color: [u8; 3], thickness: f64) -> Line {
    Line {
        color: rgba(color),
        colors: [],
        indices: [],
        points: points.iter().map(|&(x, y)| vec3(x, y, 0.0)).collect(),
        pose: pose(0.0, 0.0),
        scale_invariant: false,
        thickness,
        kind,
    }
}

#[derive(Serialize)]
pub struct Sphere {
    pub color: Rgba,
    pub pose: Pose,
    pub size: Vec3,
}

#[derive(Serialize)]
pub struct Text {
    pub billboard: bool,
    pub color: Rgba,
    pub font_size: f64,
    pub pose: Pose,
    pub scale_invariant: bool,
    pub text: String,
}

/// A scene entity with every field Foxglove's schema requires (the unused primitive lists
/// empty).
#[derive(Serialize)]
pub struct Entity {
    pub arrows: Empty,
    pub cubes: Empty,
    pub cylinders: Empty,
    pub frame_id: &'static str,
    pub frame_locked: bool,
    pub id: String,
    pub lifetime: Time,
    pub lines: Vec<Line>,
    pub metadata: Empty,
    pub models: Empty,
    pub spheres: Vec<Sphere>,
    pub texts: Vec<Text>,
    pub timestamp: Time,
    pub triangles: Empty,
}

/// An entity `id` at `t_ns` in the world frame, with nothing in it yet.
pub fn entity(t_ns: u64, id: String, lifetime_ns: u64) -> Entity {
    Entity {
        arrows: [],
        cubes: [],
        cylinders: [],
        frame_id: "world",
        frame_locked: false,
        id,
        lifetime: time(lifetime_ns),
        lines: Vec::new(),
        metadata: [],
        models: [],
        spheres: Vec::new(),
        texts: Vec::new(),
        timestamp: time(t_ns),
        triangles: [],
    }
}

#[derive(Serialize)]
pub struct Deletion {
    pub id: &'static str,
    pub timestamp: Time,
    #[serde(rename = "type")]
    pub kind: u8,
}

/// `foxglove.SceneUpdate`.
#[derive(Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<Deletion>,
    pub entities: Vec<Entity>,
}

#[derive(Serialize)]
pub struct Transform {
    pub child_frame_id: String,
    pub parent_frame_id: &'static str,
    pub rotation: Quat,
    pub timestamp: Time,
    pub translation: Vec3,
}

/// `foxglove.FrameTransforms`.
#[derive(Serialize)]
pub struct FrameTransforms {
    pub transforms: Vec<Transform>,
}

/// A value's json, written by hand: the bytes serde_json writes for its `Serialize` (keys in the
/// declared, sorted order; floats through zmij as serde_json formats them, other numbers and
/// strings through serde_json itself), without serde's
/// per-field key escaping, which was a fifth of the export's time. `hand_written_json_is_serde_jsons`
/// compares the two.
pub trait Json {
    fn json(&self, out: &mut Vec<u8>);
}

/// A number or a string as serde_json writes it (a non-finite number as `null`).
fn scalar<T: Serialize + ?Sized>(out: &mut Vec<u8>, v: &T) {
    serde_json::to_writer(&mut *out, v).expect("a number or a string always encodes");
}

macro_rules! json_scalar {
    ($($t:ty),*) => {
        $(impl Json for $t {
            fn json(&self, out: &mut Vec<u8>) {
                scalar(out, self);
            }
        })*
    };
}

json_scalar!(u64, u8, bool, String, &'static str);

impl Json for f64 {
    /// serde_json's formatting (`zmij`, `null` when not finite), without its writer's layers.
    fn json(&self, out: &mut Vec<u8>) {
        if *self == 0.0 {
            // A third of the scene's numbers (every point's z, the unrotated poses): zmij's
            // bytes for them without running it.
            out.extend_from_slice(if self.is_sign_negative() {
                b"-0.0"
            } else {
                b"0.0"
            });
        } else if self.is_finite() {
            out.extend_from_slice(zmij::Buffer::new().format_finite(*self).as_bytes());
        } else {
            out.extend_from_slice(b"null");
        }
    }
}

impl Json for Empty {
    fn json(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(b"[]");
    }
}

impl<T: Json> Json for Vec<T> {
    fn json(&self, out: &mut Vec<u8>) {
        out.push(b'[');
        for (i, v) in self.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            v.json(out);
        }
        out.push(b']');
    }
}

/// A struct's json: its fields under the given keys, in the given (sorted) order.
macro_rules! json_struct {
    ($t:ty { $($key:literal => $field:ident),+ $(,)? }) => {
        impl Json for $t {
            fn json(&self, out: &mut Vec<u8>) {
                let mut sep = b'{';
                $(
                    out.push(sep);
                    sep = b',';
                    out.extend_from_slice(concat!("\"", $key, "\":").as_bytes());
                    self.$field.json(out);
                )+
                let _ = sep;
                out.push(b'}');
            }
        }
    };
}

json_struct!(Time { "nsec" => nsec, "sec" => sec });
json_struct!(Vec3 { "x" => x, "y" => y, "z" => z });
json_struct!(Quat { "w" => w, "x" => x, "y" => y, "z" => z });
json_struct!(Pose { "orientation" => orientation, "position" => position });
json_struct!(Rgba { "a" => a, "b" => b, "g" => g, "r" => r });
json_struct!(Line {
    "color" => color, "colors" => colors, "indices" => indices, "points" => points,
    "pose" => pose, "scale_invariant" => scale_invariant, "thickness" => thickness,
    "type" => kind,
});
json_struct!(Sphere { "color" => color, "pose" => pose, "size" => size });
json_struct!(Text {
    "billboard" => billboard, "color" => color, "font_size" => font_size, "pose" => pose,
    "scale_invariant" => scale_invariant, "text" => text,
});
json_struct!(Entity {
    "arrows" => arrows, "cubes" => cubes, "cylinders" => cylinders, "frame_id" => frame_id,
    "frame_locked" => frame_locked, "id" => id, "lifetime" => lifetime, "lines" => lines,
    "metadata" => metadata, "models" => models, "spheres" => spheres, "texts" => texts,
    "timestamp" => timestamp, "triangles" => triangles,
});
json_struct!(Deletion { "id" => id, "timestamp" => timestamp, "type" => kind });
json_struct!(SceneUpdate { "deletions" => deletions, "entities" => entities });
json_struct!(Transform {
    "child_frame_id" => child_frame_id, "parent_frame_id" => parent_frame_id,
    "rotation" => rotation, "timestamp" => timestamp, "translation" => translation,
});
json_struct!(FrameTransforms { "transforms" => transforms });

#[cfg(test)]
mod tests {
    use super::*;

    fn hand<T: Json>(v: &T) -> String {
        let mut out = Vec::new();
        v.json(&mut out);
        String::from_utf8(out).expect("json is utf-8")
    }

    #[test]
    fn hand_written_json_is_serde_jsons() {
        let mut e = entity(1_500_000_001, "vehicle/uuv0 \"q\"".into(), 7);
        e.lines
            .push(line(2, &[(1.5, -2.25), (f64::NAN, 1e300)], [1, 2, 3], 0.3));
        e.spheres.push(Sphere {
            color: rgba([255, 0, 7]),
            pose: pose(-0.0, 0.0),
            size: vec3(2.0, 2.0, 2.0),
        });
        e.texts.push(Text {
            billboard: true,
            color: rgba([9, 9, 9]),
            font_size: 12.0,
            pose: Pose {
                orientation: quat_z(0.7),
                position: vec3(1e-7, 5.0, 0.0),
            },
            scale_invariant: true,
            text: "uuv0\n".into(),
        });
        let empty = entity(0, String::new(), 0);
        let scene = SceneUpdate {
            deletions: vec![Deletion {
                id: "",
                timestamp: time(3),
                kind: 1,
            }],
            entities: vec![e, empty],
        };
        assert_eq!(hand(&scene), serde(&scene));
        let tf = FrameTransforms {
            transforms: vec![Transform {
                child_frame_id: "target".into(),
                parent_frame_id: "world",
                rotation: quat_z(-2.5),
                timestamp: time(u64::MAX),
                translation: vec3(f64::INFINITY, 0.1, 0.0),
            }],
        };
        assert_eq!(hand(&tf), serde(&tf));
        let nothing = SceneUpdate {
            deletions: vec![],
            entities: vec![],
        };
        assert_eq!(hand(&nothing), serde(&nothing));
    }

    /// serde_json's bytes of a value.
    fn serde<T: Serialize>(v: &T) -> String {
        serde_json::to_string(v).expect("encodes")
    }
}
