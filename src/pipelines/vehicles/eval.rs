//! Evaluation of the vehicle detector on KITTI-format folders (`image_2/`, `label_2/`,
//! `calib/`) beside the [`baseline`](super::baseline) in the same run.
//!
//! # What counts
//! - A *visible vehicle* is a labelled `Car` or `Van` with truncation < 0.3, occlusion level
//!   0 or 1 and a box at least [`MIN_HEIGHT`] px high ([`KittiObject::is_visible`]).
//! - A detection *finds* a visible vehicle when their boxes overlap with IoU >= 0.5 (each
//!   vehicle and each detection matched once, greedily by IoU); the count at IoU >= 0.7 is
//!   reported too.
//! - A detection that finds no visible vehicle but overlaps another labelled vehicle (a
//!   truncated or occluded car or van, a small one, a truck, a tram) with IoU >= 0.5, or lies
//!   mostly (>= 70 % of its area) inside a `DontCare` region, is *ignored*, as KITTI's own
//!   benchmark does; every other detection (on a pedestrian too) is a *false detection*.
//! - Distance bands by box height: near (>= 60 px), middle (40-60 px), far (25-40 px).
//! - A found vehicle is *in the ego lane* when its box's bottom centre is within 1.8 m of the
//!   camera's axis on the ground (the detector's own flag is printed beside the truth).
//!
//! # The camera
//! KITTI's left colour camera: the intrinsics of `P2` in `calib/NNNNNN.txt`, 1.65 m above the
//! road, level (KITTI's cameras are mounted level; the road's own slope is not modelled).
//!
//! # The split
//! Frames numbered below [`Half::SPLIT`] are the *design* half (weights and thresholds are
//! fitted there), the others the *report* half; `vv vehicles eval` prints both.

use super::BoxPx;
use crate::camera::{Camera, Distortion, Intrinsics, Pose};
use crate::{Error, Result};
use glam::DVec2;
use std::path::{Path, PathBuf};

/// The lowest box of a visible vehicle, px.
pub const MIN_HEIGHT: f64 = 25.0;

/// KITTI's camera height above the road, metres.
pub const KITTI_CAMERA_HEIGHT_M: f64 = 1.65;

/// A labelled object of a KITTI `label_2` file.
#[derive(Debug, Clone, PartialEq)]
pub struct KittiObject {
    /// The type: `Car`, `Van`, `Truck`, `Pedestrian`, `Cyclist`, `DontCare`, ...
    pub kind: String,
    /// Truncation, 0 (inside the image) to 1 (leaving it).
    pub truncation: f64,
    /// Occlusion level: 0 fully visible, 1 partly, 2 largely occluded, 3 unknown (-1 for
    /// `DontCare`).
    pub occlusion: i32,
    /// The box `(left, top, right, bottom)`, px (KITTI's floats).
    pub bbox: (f64, f64, f64, f64),
}

impl KittiObject {
    /// The box's height, px.
    pub fn height(&self) -> f64 {
        self.bbox.3 - self.bbox.1
    }

    /// A car or van, truncation < 0.3, occlusion 0 or 1, box at least [`MIN_HEIGHT`] px.
    pub fn is_visible(&self) -> bool {
        (self.kind == "Car" || self.kind == "Van")
            && self.truncation < 0.3
            && (0..=1).contains(&self.occlusion)
            && self.height() >= MIN_HEIGHT
    }

    /// The box in integer pixels, exclusive ends.
    pub fn pixel_box(&self) -> BoxPx {
        let r = |v: f64| v.max(0.0).round() as u32;
        (
            r(self.bbox.0),
            r(self.bbox.1),
            r(self.bbox.2) + 1,
            r(self.bbox.3) + 1,
        )
    }
}

/// Parses a `label_2` file's text; a malformed row is an error naming `file` and the line.
pub fn parse_labels(text: &str, file: &str) -> Result<Vec<KittiObject>> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = |why: String| Error::Io(format!("{file}:{}: {why}", n + 1));
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 15 {
            return Err(bad(format!("{} fields, a label has 15", f.len())));
        }
        let num = |k: usize| -> Result<f64> {
            f[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("field {} ({:?}) is not a number", k + 1, f[k])))
        };
        let bbox = (num(4)?, num(5)?, num(6)?, num(7)?);
        if bbox.2 < bbox.0 || bbox.3 < bbox.1 {
            return Err(bad(format!(
                "the box {bbox:?} has right < left or bottom < top"
            )));
        }
        let occlusion = f[2]
            .parse::<i32>()
            .map_err(|_| bad(format!("occlusion {:?} is not an integer", f[2])))?;
        out.push(KittiObject {
            kind: f[0].to_string(),
            truncation: num(1)?,
            occlusion,
            bbox,
        });
    }
    Ok(out)
}

/// Parses a KITTI `calib` file's text: the intrinsics of its `P2` row (no distortion: KITTI's
/// images are rectified).
pub fn parse_calib(text: &str, file: &str) -> Result<Intrinsics> {
    for (n, line) in text.lines().enumerate() {
        let Some(rest) = line.trim().strip_prefix("P2:") else {
            continue;
        };
        let v: Vec<f64> = rest
            .split_whitespace()
            .map(|s| s.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| Error::Io(format!("{file}:{}: P2: {e}", n + 1)))?;
        if v.len() != 12 || !v.iter().all(|x| x.is_finite()) || v[0] <= 0.0 || v[5] <= 0.0 {
            return Err(Error::Io(format!(
                "{file}:{}: P2 needs 12 finite numbers with positive focal lengths",
                n + 1
            )));
        }
        return Ok(Intrinsics {
            fx: v[0],
            fy: v[5],
            cx: v[2],
            cy: v[6],
            distortion: Distortion::default(),
        });
    }
    Err(Error::Io(format!("{file}: no P2 row")))
}

/// KITTI's camera for a `width x height` frame with intrinsics `i`: 1.65 m up, level.
pub fn kitti_camera(i: Intrinsics, width: u32, height: u32) -> Camera {
    Camera {
        width,
        height,
        intrinsics: i,
        pose: Pose {
            height: KITTI_CAMERA_HEIGHT_M,
            ..Default::default()
        },
    }
}

/// One frame of a KITTI folder.
#[derive(Debug, Clone, PartialEq)]
pub struct KittiFrame {
    /// The frame's number (the file stem, e.g. 7 for `000007.png`).
    pub number: u32,
    /// The image path.
    pub image: PathBuf,
    /// The camera intrinsics (`P2`).
    pub intrinsics: Intrinsics,
    /// The labelled objects.
    pub objects: Vec<KittiObject>,
}

impl KittiFrame {
    /// The frame's half of the split.
    pub fn half(&self) -> Half {
        Half::of(self.number)
    }
}

/// Lists a KITTI folder: every `image_2/*.png` with its `label_2` and `calib` files, by
/// number. An empty folder, a missing label or calib file, or a malformed one is an error
/// naming it.
pub fn load_kitti(dir: &Path) -> Result<Vec<KittiFrame>> {
    let images = dir.join("image_2");
    let rd = std::fs::read_dir(&images).map_err(|e| {
        Error::Io(format!(
            "{}: {e} (a KITTI folder has image_2/)",
            images.display()
        ))
    })?;
    let mut frames = Vec::new();
    for entry in rd {
        let path = entry.map_err(|e| Error::Io(e.to_string()))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("png") {
            continue;
        }
        let Some(stem) = path
            .file_stem()
            .and_then(|s| s.to_str())
            .map(str::to_string)
        else {
            continue;
        };
        let Ok(number) = stem.parse::<u32>() else {
            continue;
        };
        let read = |sub: &str| -> Result<(String, String)> {
            let p = dir.join(sub).join(format!("{stem}.txt"));
            let name = p.display().to_string();
            std::fs::read_to_string(&p)
                .map(|t| (t, name.clone()))
                .map_err(|e| Error::Io(format!("{name}: {e}")))
        };
        let (labels, lname) = read("label_2")?;
        let (calib, cname) = read("calib")?;
        frames.push(KittiFrame {
            number,
            image: path,
            intrinsics: parse_calib(&calib, &cname)?,
            objects: parse_labels(&labels, &lname)?,
        });
    }
    if frames.is_empty() {
        return Err(Error::Io(format!(
            "{}: no NNNNNN.png frames",
            images.display()
        )));
    }
    frames.sort_by_key(|f| f.number);
    Ok(frames)
}

/// The two halves of the shared frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Half {
    /// Frames numbered below 20 (`Half::SPLIT`): weights and thresholds are fitted on these.
    Design,
    /// Frames numbered 20 (`Half::SPLIT`) and above: reported, never tuned on.
    Report,
}

impl Half {
    /// The first frame number of the report half.
    pub const SPLIT: u32 = 20;

    /// The half of frame `number`.
    pub fn of(number: u32) -> Half {
        if number < Half::SPLIT {
            Half::Design
        } else {
            Half::Report
        }
    }
}

/// Intersection over union of two boxes with exclusive ends.
pub fn iou(a: BoxPx, b: BoxPx) -> f64 {
    crate::pipelines::signs::iou(a, b)
}

fn inside_fraction(a: BoxPx, region: BoxPx) -> f64 {
    let ix = a.2.min(region.2).saturating_sub(a.0.max(region.0)) as f64;
    let iy = a.3.min(region.3).saturating_sub(a.1.max(region.1)) as f64;
    ix * iy / (((a.2 - a.0) * (a.3 - a.1)) as f64).max(1.0)
}

/// Distance bands by box height.
pub const BANDS: [(&str, f64, f64); 3] = [
    (">= 60 px", 60.0, f64::INFINITY),
    ("40-60 px", 40.0, 60.0),
    ("25-40 px", 25.0, 40.0),
];

/// The counts of one method over some frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Frames scored.
    pub frames: usize,
    /// Visible vehicles.
    pub vehicles: usize,
    /// Visible vehicles found at IoU >= 0.5.
    pub found: usize,
    /// Visible vehicles found at IoU >= 0.7.
    pub found_70: usize,
    /// Detections.
    pub detections: usize,
    /// False detections.
    pub false_detections: usize,
    /// Per band of [`BANDS`]: (visible, found).
    pub by_height: [(usize, usize); 3],
    /// Found vehicles in the ego lane (truth), and of those, flagged in the ego lane.
    pub ego: (usize, usize),
    /// Visible vehicles of height >= 40 px: (visible, found).
    pub tall: (usize, usize),
}

impl Tally {
    /// Scores one frame: `dets` are boxes with the detector's ego-lane flag, `cam` the frame's
    /// camera.
    pub fn add(&mut self, objects: &[KittiObject], dets: &[(BoxPx, bool)], cam: &Camera) {
        self.frames += 1;
        self.detections += dets.len();
        let visible: Vec<&KittiObject> = objects.iter().filter(|o| o.is_visible()).collect();
        self.vehicles += visible.len();
        // Greedy matching by IoU over every (vehicle, detection) pair.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, o) in visible.iter().enumerate() {
            for (j, d) in dets.iter().enumerate() {
                let v = iou(o.pixel_box(), d.0);
                if v >= 0.5 {
                    pairs.push((v, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut vused = vec![false; visible.len()];
        let mut dused = vec![false; dets.len()];
        for (v, i, j) in pairs {
            if vused[i] || dused[j] {
                continue;
            }
            vused[i] = true;
            dused[j] = true;
            self.found += 1;
            if v >= 0.7 {
                self.found_70 += 1;
            }
            let o = visible[i];
            self.count(o, 1);
            let bottom = DVec2::new((o.bbox.0 + o.bbox.2) / 2.0, o.bbox.3);
            if cam
                .pixel_to_ground(bottom)
                .is_some_and(|g| (g.x - cam.pose.lateral).abs() <= 1.8)
            {
                self.ego.0 += 1;
                if dets[j].1 {
                    self.ego.1 += 1;
                }
            }
        }
        for o in &visible {
            self.count(o, 0);
        }
        for (j, d) in dets.iter().enumerate() {
            if dused[j] {
                continue;
            }
            let ignored = objects.iter().any(|o| {
                let b = o.pixel_box();
                match o.kind.as_str() {
                    "DontCare" => inside_fraction(d.0, b) >= 0.7,
                    "Car" | "Van" | "Truck" | "Tram" => !o.is_visible() && iou(b, d.0) >= 0.5,
                    _ => false,
                }
            });
            if !ignored {
                self.false_detections += 1;
            }
        }
    }

    /// Counts `o` in its height band and the >= 40 px count: as visible (`slot` 0) or found
    /// (`slot` 1).
    fn count(&mut self, o: &KittiObject, slot: usize) {
        let bump = |pair: &mut (usize, usize)| {
            if slot == 0 {
                pair.0 += 1
            } else {
                pair.1 += 1
            }
        };
        if o.height() >= 40.0 {
            bump(&mut self.tall);
        }
        if let Some(b) = BANDS
            .iter()
            .position(|b| o.height() >= b.1 && o.height() < b.2)
        {
            bump(&mut self.by_height[b]);
        }
    }

    /// Found / visible (0 when there are none).
    pub fn recall(&self) -> f64 {
        self.found as f64 / (self.vehicles as f64).max(1.0)
    }

    /// Recall of the vehicles at least 40 px high.
    pub fn recall_tall(&self) -> f64 {
        self.tall.1 as f64 / (self.tall.0 as f64).max(1.0)
    }

    /// False detections a frame.
    pub fn false_per_frame(&self) -> f64 {
        self.false_detections as f64 / (self.frames as f64).max(1.0)
    }

    /// Found / (found + false) (1 with no detection).
    pub fn precision(&self) -> f64 {
        let d = self.found + self.false_detections;
        if d == 0 {
            1.0
        } else {
            self.found as f64 / d as f64
        }
    }

    /// (Feature `eval`.) The tally as the JSON object of `vv vehicles eval --json`.
    #[cfg(feature = "eval")]
    pub fn to_json(&self) -> serde_json::Value {
        let bands: serde_json::Map<String, serde_json::Value> = BANDS
            .iter()
            .zip(self.by_height)
            .map(|(b, (n, f))| {
                let recall = f as f64 / (n as f64).max(1.0);
                (
                    b.0.to_string(),
                    serde_json::json!({"vehicles": n, "found": f, "recall": recall}),
                )
            })
            .collect();
        serde_json::json!({
            "frames": self.frames,
            "vehicles": self.vehicles,
            "found": self.found,
            "found_iou70": self.found_70,
            "recall": self.recall(),
            "recall_40px": self.recall_tall(),
            "false_per_frame": self.false_per_frame(),
            "precision": self.precision(),
            "ego_lane": {"found": self.ego.0, "flagged": self.ego.1},
            "by_height": bands,
        })
    }
}

/// The table of `vv vehicles eval`: one row a (half, method). "ego lane" is found vehicles
/// in the ego lane flagged so by the method / found vehicles in the ego lane.
pub fn table(rows: &[(&str, &str, &Tally)]) -> String {
    let mut s = format!(
        "{:<7} {:<9} {:>6} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>6} {:>9}\n",
        "half",
        "method",
        "frames",
        "vehicles",
        "found@.5",
        "recall",
        ">=40px",
        "@.7",
        ">=60",
        "40-60",
        "25-40",
        "FP/fr",
        "ego lane"
    );
    for (half, method, t) in rows {
        let band = |b: usize| {
            let (n, f) = t.by_height[b];
            format!("{f}/{n}")
        };
        s += &format!(
            "{:<7} {:<9} {:>6} {:>8} {:>9} {:>7.1}% {:>7.1}% {:>8} {:>8} {:>8} {:>9} {:>6.2} {:>9}\n",
            half,
            method,
            t.frames,
            t.vehicles,
            t.found,
            100.0 * t.recall(),
            100.0 * t.recall_tall(),
            t.found_70,
            band(0),
            band(1),
            band(2),
            t.false_per_frame(),
            format!("{}/{}", t.ego.1, t.ego.0)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_parse_and_errors_name_the_line() {
        let text = "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57\n\
                    DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10\n";
        let o = parse_labels(text, "x.txt").unwrap();
        assert_eq!(o.len(), 2);
        assert_eq!(o[0].kind, "Car");
        assert!((o[0].height() - 21.58).abs() < 1e-9);
        assert!(!o[0].is_visible(), "21.6 px is below the 25 px floor");
        let bad = "Car 0.00 0 1.85 387.63 abc 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57";
        let e = parse_labels(&format!("{text}{bad}"), "x.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.txt:3"), "{e}");
        let e = parse_labels("Car 0 0", "y.txt").unwrap_err().to_string();
        assert!(e.contains("y.txt:1"), "{e}");
    }

    #[test]
    fn calib_gives_p2() {
        let text =
            "P0: 1 0 2 0 0 1 3 0 0 0 1 0\nP2: 721.5 0 609.5 44.8 0 721.5 172.8 0.2 0 0 1 0.003\n";
        let i = parse_calib(text, "c.txt").unwrap();
        assert_eq!((i.fx, i.fy, i.cx, i.cy), (721.5, 721.5, 609.5, 172.8));
        assert!(parse_calib("P2: 1 2 3", "c.txt").is_err());
        assert!(parse_calib("P0: 1 0 2 0 0 1 3 0 0 0 1 0", "c.txt").is_err());
    }

    #[test]
    fn matching_counts_found_false_and_ignored() {
        let cam = kitti_camera(
            Intrinsics {
                fx: 721.5,
                fy: 721.5,
                cx: 609.5,
                cy: 172.8,
                distortion: Distortion::default(),
            },
            1242,
            375,
        );
        let car = KittiObject {
            kind: "Car".into(),
            truncation: 0.0,
            occlusion: 0,
            bbox: (600.0, 180.0, 700.0, 260.0),
        };
        let dc = KittiObject {
            kind: "DontCare".into(),
            truncation: -1.0,
            occlusion: -1,
            bbox: (0.0, 150.0, 200.0, 220.0),
        };
        let mut t = Tally::default();
        let dets = [
            ((602, 182, 700, 260), true),  // the car
            ((605, 185, 700, 262), true),  // a duplicate: false
            ((10, 160, 60, 200), false),   // inside DontCare: ignored
            ((900, 200, 950, 240), false), // nothing there: false
        ];
        t.add(&[car, dc], &dets, &cam);
        assert_eq!(
            (t.vehicles, t.found, t.found_70, t.false_detections),
            (1, 1, 1, 2)
        );
        assert_eq!(t.by_height[0], (1, 1));
        assert_eq!(t.ego, (1, 1));
        assert_eq!(Half::of(19), Half::Design);
        assert_eq!(Half::of(20), Half::Report);
    }
}
