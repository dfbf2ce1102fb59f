//! `replay.html`: one self-contained page (no network, no external script or font) that animates
//! a run — the arm's links from the logged joint positions (poses by the model's forward
//! kinematics, here, embedded as data), the obstacles, the push and contact forces as arrows —
//! with a time slider, play and pause, speed, a choice of view, and live gauges of the tank
//! energy and of S_o − W_ext, the variants side by side. Decimated to the display rate and
//! capped in frames, so its size does not grow with the run. `#selftest` in the page's address
//! makes it check itself (a frame drawn, the drawing changed by the slider, no script error)
//! and write the result into `#selftest`; `#t=1.2` opens it at that time.

use crate::engine::Sample;
use crate::engine::scenery::{Obstacle, ObstacleShape};
use crate::model::dynamics::forward_kinematics;
use crate::model::{Data, RobotModel};
use serde::Serialize;
use serde::ser::{SerializeSeq, Serializer};
use std::io::{self, Write};
use std::sync::Arc;

/// Frames per second of the replay, the most frames a variant keeps, and the most poses of
/// moving obstacles the page holds (a pose every `stride` frames).
const FPS: f64 = 30.0;
const MAX_FRAMES: usize = 1800;
const MAX_OBSTACLE_POSES: usize = 20_000;

/// What the replay needs of the scene besides the samples.
#[derive(Clone, Debug)]
pub struct ReplayScene {
    pub model: Arc<RobotModel>,
    /// The arm's base in the world \[m\], the obstacles, the run's duration \[s\].
    pub base: [f64; 3],
    pub obstacles: Vec<Obstacle>,
    pub duration: f64,
    /// Each person's drawn radius (its shape's bounding sphere) \[m\].
    pub people: Vec<f64>,
}

impl PartialEq for ReplayScene {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.model, &o.model)
            && self.base == o.base
            && self.obstacles == o.obstacles
            && self.duration == o.duration
            && self.people == o.people
    }
}

/// One obstacle as the page draws it: its shape and its pose every `stride` frames (one pose
/// if fixed). Obstacles move by their scripts alone, so the variants share them.
#[derive(Serialize)]
struct ObstacleView {
    kind: &'static str,
    size: [f64; 3],
    stride: usize,
    /// Rows of a 3 × 3 rotation and a position.
    poses: Vec<[f64; 12]>,
}

/// One variant's frames, in vectors allocated for `MAX_FRAMES` when the variant begins, so the
/// memory of a run does not depend on its duration.
#[derive(Serialize)]
struct Track {
    name: String,
    label: String,
    t: Vec<f64>,
    /// The chain's points (base, joint origins, tip), xyz, per frame (one flat vector, written
    /// as one array per frame).
    #[serde(serialize_with = "frames_of")]
    chain: Frames,
    /// Push and contact force and point: fx fy fz px py pz, per frame.
    push: Vec<[f64; 6]>,
    contact: Vec<[f64; 6]>,
    tank: Vec<f64>,
    residual: Vec<f64>,
    /// With more than two levels: each level's applied and desired stiffness, per frame (one
    /// flat vector, written as one array of 2r numbers per frame; empty otherwise).
    #[serde(serialize_with = "frames_of")]
    levels: Frames,
    /// With people: x, y, z, drawn radius and the share of the energy limit used (the larger of
    /// the predicted and the transferred energy over the limit) of each person, per frame.
    #[serde(serialize_with = "frames_of")]
    people: Frames,
}

/// Equal-length frames kept in one vector.
struct Frames {
    values: Vec<f64>,
    width: usize,
}

fn frames_of<S: Serializer>(f: &Frames, s: S) -> Result<S::Ok, S::Error> {
    let mut seq = s.serialize_seq(Some(f.values.len() / f.width.max(1)))?;
    for frame in f.values.chunks(f.width.max(1)) {
        seq.serialize_element(frame)?;
    }
    seq.end()
}

/// Writes through to `inner`, turning every `<` into `\u003c`, so that nothing in the JSON
/// (`</script>`, `<!--`) can end or change the script element it is embedded in (`<` can only
/// occur inside a JSON string, where `\u003c` is `<`).
struct ScriptSafe<W: Write>(W);

impl<W: Write> Write for ScriptSafe<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        for (i, part) in buf.split(|&b| b == b'<').enumerate() {
            if i > 0 {
                self.0.write_all(b"\\u003c")?;
            }
            self.0.write_all(part)?;
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

/// The frames of a run, kept as the samples come.
pub struct ReplayData {
    scene: ReplayScene,
    data: Data,
    interval: f64,
    next: f64,
    tracks: Vec<Track>,
}

/// Four decimals of a metre are a tenth of a millimetre: enough for the eye, and small.
fn r4(x: f64) -> f64 {
    if x.is_finite() { (x * 1e4).round() / 1e4 } else { 0.0 }
}

fn shape_of(o: &Obstacle) -> (&'static str, [f64; 3]) {
    match &o.shape {
        ObstacleShape::Cuboid { half_extents } => ("box", *half_extents),
        ObstacleShape::Ball { radius } => ("ball", [*radius; 3]),
        ObstacleShape::Capsule { half_height, radius } => ("capsule", [*radius, *radius, *half_height]),
        ObstacleShape::HalfSpace { normal } => ("plane", *normal),
    }
}

fn pose_row(o: &Obstacle, t: f64) -> [f64; 12] {
    let iso = o.pose_at(t);
    let r = iso.rotation.to_rotation_matrix();
    let p = iso.translation.vector;
    let m = r.matrix();
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
        p.x,
        p.y,
        p.z,
    ]
    .map(r4)
}

impl ReplayData {
    pub fn new(scene: ReplayScene) -> Self {
        let interval = (1.0 / FPS).max(scene.duration / MAX_FRAMES as f64);
        Self {
            data: Data::new(&scene.model),
            scene,
            interval,
            next: 0.0,
            tracks: Vec::new(),
        }
    }

    pub fn begin_variant(&mut self, name: &str, label: &str) {
        self.next = f64::NEG_INFINITY;
        let width = 3 * (self.data.body_position.len() + 2);
        self.tracks.push(Track {
            name: name.to_string(),
            label: label.to_string(),
            t: Vec::with_capacity(MAX_FRAMES),
            chain: Frames {
                values: Vec::with_capacity(MAX_FRAMES * width),
                width,
            },
            push: Vec::with_capacity(MAX_FRAMES),
            contact: Vec::with_capacity(MAX_FRAMES),
            tank: Vec::with_capacity(MAX_FRAMES),
            residual: Vec::with_capacity(MAX_FRAMES),
            levels: Frames {
                values: Vec::new(),
                width: 0,
            },
            people: Frames {
                values: Vec::with_capacity(MAX_FRAMES * 5 * self.scene.people.len()),
                width: 5 * self.scene.people.len(),
            },
        });
    }

    /// Keeps the sample if a frame is due (the display rate).
    pub fn sample(&mut self, s: &Sample) {
        let t = s.t();
        let Some(track) = self.tracks.last_mut() else { return };
        if t < self.next || track.t.len() >= MAX_FRAMES || !s.q.iter().all(|x| x.is_finite()) {
            return;
        }
        self.next = if self.next.is_finite() {
            self.next + self.interval
        } else {
            t + self.interval
        };
        forward_kinematics(&self.scene.model, &mut self.data, s.q.as_slice(), None);
        let b = nalgebra::Vector3::from(self.scene.base);
        let chain = &mut track.chain.values;
        chain.extend([b.x, b.y, b.z].map(r4));
        for p in &self.data.body_position {
            chain.extend((p + b).iter().map(|x| r4(*x)));
        }
        chain.extend((self.data.tip_placement.translation.vector + b).iter().map(|x| r4(*x)));
        let l = &s.ledger;
        let arrow = |f: &nalgebra::Vector3<f64>, p: &nalgebra::Vector3<f64>| [f.x, f.y, f.z, p.x, p.y, p.z].map(r4);
        track.t.push(r4(t));
        track.push.push(arrow(&l.push_force, &l.push_point));
        track.contact.push(arrow(&l.contact_force, &l.contact_point));
        track.tank.push(r4(s.control.tank_energy));
        track.residual.push(r4(l.energy_residual));
        if s.people.len() == self.scene.people.len() {
            for (p, r) in s.people.iter().zip(&self.scene.people) {
                let used = p.energy_transferred.max(p.control.energy_predicted) / p.control.energy_limit.max(1e-300);
                track
                    .people
                    .values
                    .extend([p.position.x, p.position.y, p.position.z, *r, used].map(r4));
            }
        }
        let levels = &s.control.levels;
        if track.levels.width == 0 && !levels.is_empty() && track.t.len() == 1 {
            track.levels.width = 2 * levels.len();
            track.levels.values.reserve_exact(MAX_FRAMES * track.levels.width);
        }
        if track.levels.width == 2 * levels.len() && !levels.is_empty() {
            track
                .levels
                .values
                .extend(levels.iter().flat_map(|l| [r4(l.stiffness), r4(l.stiffness_desired)]));
        }
    }

    /// The obstacles at the frames of the longest track, a pose every `stride` frames for the
    /// moving ones so that all of them together hold at most `MAX_OBSTACLE_POSES`.
    fn obstacle_views(&self) -> Vec<ObstacleView> {
        let times: &[f64] = self.tracks.iter().map(|t| t.t.as_slice()).max_by_key(|t| t.len()).unwrap_or(&[]);
        let moving = self.scene.obstacles.iter().filter(|o| !o.script.is_empty()).count();
        let stride = (moving * times.len()).div_ceil(MAX_OBSTACLE_POSES).max(1);
        self.scene
            .obstacles
            .iter()
            .map(|o| {
                let (kind, size) = shape_of(o);
                let poses = if o.script.is_empty() {
                    vec![pose_row(o, times.first().copied().unwrap_or(0.0))]
                } else {
                    times.iter().step_by(stride).map(|&t| pose_row(o, t)).collect()
                };
                ObstacleView { kind, size, stride, poses }
            })
            .collect()
    }

    /// Writes the page: the template with the frames streamed in as JSON, never held whole.
    pub fn write_html(&self, title: &str, out: &mut impl Write) -> io::Result<()> {
        #[derive(Serialize)]
        struct Page<'a> {
            title: &'a str,
            tracks: &'a [Track],
            obstacles: Vec<ObstacleView>,
        }
        let title_html = crate::text::escape(title).replace('&', "&amp;").replace('<', "&lt;");
        let (head, tail) = TEMPLATE.split_once("@DATA@").expect("the template has a data slot");
        out.write_all(head.replace("@TITLE@", &title_html).as_bytes())?;
        let page = Page {
            title,
            tracks: &self.tracks,
            obstacles: self.obstacle_views(),
        };
        serde_json::to_writer(ScriptSafe(&mut *out), &page).map_err(io::Error::other)?;
        out.write_all(tail.replace("@TITLE@", &title_html).as_bytes())
    }
}

const TEMPLATE: &str = include_str!("replay.html");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_json_cannot_end_its_script_element() {
        let mut out = Vec::new();
        let text = serde_json::json!({ "label": "a</script><!--<script>alert(1)</script>", "n": [1.5, 2] });
        // Split writes: `<` at the end of one write, `/` at the start of the next.
        let mut w = ScriptSafe(&mut out);
        let json = serde_json::to_vec(&text).unwrap();
        let at = json.iter().position(|&b| b == b'<').unwrap() + 1;
        w.write_all(&json[..at]).unwrap();
        w.write_all(&json[at..]).unwrap();
        let s = String::from_utf8(out).unwrap();
        assert!(!s.contains('<'), "{s}");
        let back: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(back, text);
    }
}
