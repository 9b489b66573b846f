//! MCAP recordings with Foxglove's well-known schemas (JSON encoding), so that
//! Foxglove opens them without plugins: per camera `foxglove.CompressedImage` (PNG)
//! and `foxglove.CameraCalibration`; `foxglove.FrameTransforms` for world → rig →
//! cameras; ground-truth spears as `foxglove.SceneUpdate` cylinders (green:
//! harvestable, grey: not). Closed-loop recordings (`run --record`) add the robot's
//! platform to the transforms and the pipeline's tracks and targets as scene entities.
//!
//! JSON-encoded Foxglove messages carry bytes as base64 and times as
//! `{"sec", "nsec"}`; each channel's schema is a JSON Schema named after the Foxglove
//! type, which is how Foxglove recognises it.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use anyhow::{Context, Result};
use base64::Engine;
use glam::{Affine3A, Quat, Vec3};
use render::CameraImage;
use serde_json::{Value, json};

/// Topic of the ground-truth spears.
pub const SPEARS_TOPIC: &str = "/ground_truth/spears";
/// Topic of the frame transforms.
pub const TF_TOPIC: &str = "/tf";
/// Topic of the pipeline's valid tracks (closed loop).
pub const TRACKS_TOPIC: &str = "/perception/tracks";
/// Topic of the pipeline's harvest targets (closed loop).
pub const TARGETS_TOPIC: &str = "/perception/targets";

/// A tapered cylinder from base to tip (a spear, a stump, a track), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    /// Base centre, m.
    pub base_m: Vec3,
    /// Tip centre, m.
    pub tip_m: Vec3,
    /// Diameter at the base, m.
    pub diameter_m: f32,
    /// Tip/base diameter ratio.
    pub taper: f32,
    /// Colour, RGBA in [0, 1].
    pub rgba: [f32; 4],
}

impl Cylinder {
    /// A ground-truth spear (green: harvestable, grey: not).
    #[must_use]
    pub fn spear(s: &scenes::Spear) -> Self {
        Self {
            base_m: s.base_m,
            tip_m: s.tip_m,
            diameter_m: s.diameter_m,
            taper: s.taper,
            rgba: if s.harvestable { [0.1, 0.9, 0.1, 1.0] } else { [0.6, 0.6, 0.6, 0.8] },
        }
    }
}

fn schema(name: &str, properties: Value) -> Vec<u8> {
    serde_json::to_vec(&json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "type": "object",
        "properties": properties,
    }))
    .unwrap_or_default()
}

fn time(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn pose(a: &Affine3A) -> (Value, Value) {
    let (_, r, t) = a.to_scale_rotation_translation();
    (json!({"x": t.x, "y": t.y, "z": t.z}), json!({"x": r.x, "y": r.y, "z": r.z, "w": r.w}))
}

/// A recording: schemas and channels are registered on first use.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `w`.
    ///
    /// # Errors
    /// The MCAP header cannot be written.
    pub fn new(w: W) -> Result<Self> {
        let writer = mcap::WriteOptions::new().compression(None).profile("").library("harvest-twin").create(w)?;
        Ok(Self { writer, channels: BTreeMap::new(), sequence: 0 })
    }

    fn channel(&mut self, topic: &str, schema_name: &str, properties: Value) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let sid = self.writer.add_schema(schema_name, "jsonschema", &schema(schema_name, properties))?;
        let id = self.writer.add_channel(sid, topic, "json", &BTreeMap::new())?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    fn write(&mut self, topic: &str, schema_name: &str, properties: Value, t_ns: u64, msg: &Value) -> Result<()> {
        let channel_id = self.channel(topic, schema_name, properties)?;
        self.sequence += 1;
        let header = mcap::records::MessageHeader { channel_id, sequence: self.sequence, log_time: t_ns, publish_time: t_ns };
        self.writer.write_to_known_channel(&header, &serde_json::to_vec(msg)?)?;
        Ok(())
    }

    /// One camera's PNG image and its calibration at `t_ns` (nanoseconds).
    ///
    /// # Errors
    /// The image cannot be encoded or written.
    pub fn camera(&mut self, img: &CameraImage, png: &[u8], t_ns: u64) -> Result<()> {
        self.camera_encoded(img, png, "png", t_ns)
    }

    /// One camera's encoded image (`format`: `png` or `jpeg`) and its calibration at
    /// `t_ns` (nanoseconds).
    ///
    /// # Errors
    /// The message cannot be written.
    pub fn camera_encoded(&mut self, img: &CameraImage, data: &[u8], format: &str, t_ns: u64) -> Result<()> {
        let b64 = base64::engine::general_purpose::STANDARD.encode(data);
        let msg = json!({"timestamp": time(t_ns), "frame_id": img.name, "data": b64, "format": format});
        let props = json!({"timestamp": {"type": "object"}, "frame_id": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}});
        self.write(&format!("/{}/image", img.name), "foxglove.CompressedImage", props, t_ns, &msg)?;
        let k = img.intrinsics;
        let msg = json!({
            "timestamp": time(t_ns),
            "frame_id": img.name,
            "width": img.width,
            "height": img.height,
            "distortion_model": "plumb_bob",
            "D": img.distortion,
            "K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        });
        let props = json!({"timestamp": {"type": "object"}, "frame_id": {"type": "string"}, "width": {"type": "integer"}, "height": {"type": "integer"},
            "distortion_model": {"type": "string"}, "D": {"type": "array"}, "K": {"type": "array"}, "R": {"type": "array"}, "P": {"type": "array"}});
        self.write(&format!("/{}/calibration", img.name), "foxglove.CameraCalibration", props, t_ns, &msg)
    }

    /// Frame transforms world → rig, rig → each camera, and rig → each of `extra`
    /// (e.g. the robot's platform) at `t_ns`. Camera poses are given in the world.
    ///
    /// # Errors
    /// The message cannot be written.
    pub fn transforms(
        &mut self,
        world_from_rig: &Affine3A,
        cameras: &[(String, Affine3A)],
        extra: &[(&str, Affine3A)],
        t_ns: u64,
    ) -> Result<()> {
        let mut tfs = Vec::new();
        let (t, r) = pose(world_from_rig);
        tfs.push(json!({"timestamp": time(t_ns), "parent_frame_id": "world", "child_frame_id": "rig", "translation": t, "rotation": r}));
        let rig_from_world = world_from_rig.inverse();
        for (name, world_from_camera) in cameras {
            let (t, r) = pose(&(rig_from_world * *world_from_camera));
            tfs.push(json!({"timestamp": time(t_ns), "parent_frame_id": "rig", "child_frame_id": name, "translation": t, "rotation": r}));
        }
        for (name, rig_from_child) in extra {
            let (t, r) = pose(rig_from_child);
            tfs.push(json!({"timestamp": time(t_ns), "parent_frame_id": "rig", "child_frame_id": name, "translation": t, "rotation": r}));
        }
        let props = json!({"transforms": {"type": "array"}});
        self.write(TF_TOPIC, "foxglove.FrameTransforms", props, t_ns, &json!({"transforms": tfs}))
    }

    /// Ground-truth spears as cylinders from base to tip in the world frame.
    ///
    /// # Errors
    /// The message cannot be written.
    pub fn spears(&mut self, spears: &[scenes::Spear], t_ns: u64) -> Result<()> {
        let c: Vec<Cylinder> = spears.iter().map(Cylinder::spear).collect();
        self.cylinders(SPEARS_TOPIC, "spears", "world", &c, t_ns)
    }

    /// One `foxglove.SceneUpdate` on `topic` with one entity `id` made of cylinders in
    /// `frame_id`.
    ///
    /// # Errors
    /// The message cannot be written.
    pub fn cylinders(&mut self, topic: &str, id: &str, frame_id: &str, cylinders: &[Cylinder], t_ns: u64) -> Result<()> {
        let cylinders: Vec<Value> = cylinders
            .iter()
            .map(|c| {
                let chord = c.tip_m - c.base_m;
                let len = chord.length().max(1e-4);
                let rot = Quat::from_rotation_arc(Vec3::Z, chord / len);
                let mid = c.base_m + 0.5 * chord;
                let [r, g, b, a] = c.rgba;
                json!({
                    "pose": {"position": {"x": mid.x, "y": mid.y, "z": mid.z}, "orientation": {"x": rot.x, "y": rot.y, "z": rot.z, "w": rot.w}},
                    "size": {"x": c.diameter_m, "y": c.diameter_m, "z": len},
                    "bottom_scale": 1.0,
                    "top_scale": c.taper,
                    "color": {"r": r, "g": g, "b": b, "a": a},
                })
            })
            .collect();
        let entity = json!({
            "timestamp": time(t_ns), "frame_id": frame_id, "id": id, "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
            "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": cylinders, "lines": [], "triangles": [], "texts": [], "models": [],
        });
        let props = json!({"deletions": {"type": "array"}, "entities": {"type": "array"}});
        self.write(topic, "foxglove.SceneUpdate", props, t_ns, &json!({"deletions": [], "entities": [entity]}))
    }

    /// Finishes the file (summary, indexes).
    ///
    /// # Errors
    /// The summary cannot be written.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().context("finishing the MCAP file")?;
        Ok(())
    }
}
