//! Evaluation of the sign detector on labelled road scenes (GTSDB's `gt.txt` format) beside
//! the [`baseline`](super::baseline) in the same run.
//!
//! A detection *finds* a ground-truth sign when their boxes overlap with IoU >= 0.5 (each
//! sign and each detection matched once, greedily by detection score); a detection that
//! overlaps no labelled sign at all is a *false detection*. Detections on labelled signs out
//! of scope (blue mandatory signs, white "other" signs) are neither found nor false: the
//! frame is labelled there, and this detector does not look for them. Precision is found /
//! (found + false). Sizes are `max(width, height)` of the labelled box, px.
//!
//! GTSDB's categories (class ids in GTSRB numbering): prohibitory 0-5, 7-10, 15, 16; danger
//! 11, 18-31; mandatory 33-40; other 6, 12, 13, 14, 17, 32, 41, 42. The red-bordered scope
//! is prohibitory + danger + yield (13), stop (14) and no entry (17).
//!
//! The shared frames are split by number into a *design* half (to fit thresholds) and a
//! *report* half ([`Half`]); `vv signs eval` prints both.

use super::Detection;
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// A labelled sign.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GtSign {
    /// The frame's file name (e.g. `00300.jpg`).
    pub file: String,
    /// The box `(x0, y0, x1, y1)`, px, `x1`/`y1` exclusive (GTSDB's inclusive corners + 1).
    pub bbox: (u32, u32, u32, u32),
    /// The class id (GTSRB numbering).
    pub class_id: u32,
}

impl GtSign {
    /// The sign's size: the larger side of its box, px.
    pub fn size(&self) -> u32 {
        (self.bbox.2 - self.bbox.0).max(self.bbox.3 - self.bbox.1)
    }
}

/// Reads a GTSDB `gt.txt`: one `NNNNN.jpg;x1;y1;x2;y2;ClassId` line a sign (inclusive
/// corners). A malformed line is an error naming it.
pub fn load_gt(path: &Path) -> Result<Vec<GtSign>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    parse_gt(&text).map_err(|(n, why)| Error::Io(format!("{}:{n}: {why}", path.display())))
}

/// [`load_gt`] on text; the error gives the 1-based line number and why.
pub fn parse_gt(text: &str) -> std::result::Result<Vec<GtSign>, (usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(';').collect();
        if f.len() != 6 || f[0].is_empty() {
            return Err((
                n + 1,
                format!("expected FILE;x1;y1;x2;y2;ClassId, got {line:?}"),
            ));
        }
        let mut v = [0u32; 5];
        for (i, s) in f[1..].iter().enumerate() {
            v[i] = s
                .trim()
                .parse()
                .map_err(|_| (n + 1, format!("{s:?} is not a non-negative integer")))?;
        }
        let [x1, y1, x2, y2, class_id] = v;
        if x2 < x1 || y2 < y1 {
            return Err((n + 1, format!("the box ({x1}, {y1})-({x2}, {y2}) is empty")));
        }
        out.push(GtSign {
            file: f[0].to_string(),
            bbox: (x1, y1, x2 + 1, y2 + 1),
            class_id,
        });
    }
    Ok(out)
}

/// GTSDB's sign categories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Category {
    /// Red-bordered circles (speed limits, no overtaking, ...).
    Prohibitory,
    /// Red triangles pointing up.
    Danger,
    /// Blue circles (out of this detector's scope).
    Mandatory,
    /// The rest: yield, stop, no entry (red) and the white end-of and priority signs.
    Other,
}

impl Category {
    /// The category of a GTSRB class id.
    pub fn of(class_id: u32) -> Category {
        match class_id {
            0..=5 | 7..=10 | 15 | 16 => Category::Prohibitory,
            11 | 18..=31 => Category::Danger,
            33..=40 => Category::Mandatory,
            _ => Category::Other,
        }
    }

    /// The category's name as printed.
    pub fn name(self) -> &'static str {
        match self {
            Category::Prohibitory => "prohibitory",
            Category::Danger => "danger",
            Category::Mandatory => "mandatory",
            Category::Other => "other",
        }
    }
}

/// True for the red signs this detector looks for (see the module docs).
pub fn is_red(class_id: u32) -> bool {
    matches!(
        Category::of(class_id),
        Category::Prohibitory | Category::Danger
    ) || matches!(class_id, 13 | 14 | 17)
}

/// The two halves of the shared frames, split by frame number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// Frames numbered below [`Half::SPLIT`]: thresholds are fitted on these.
    Design,
    /// Frames numbered [`Half::SPLIT`] and above: reported, never tuned on.
    Report,
}

impl Half {
    /// The first frame number of the report half (GTSDB frames 00300..00599 are shared).
    pub const SPLIT: u32 = 450;

    /// The half of a frame file named by its number (`00450.jpg`); names without a number
    /// are in the report half.
    pub fn of(file: &str) -> Half {
        let stem = file.split('.').next().unwrap_or("");
        match stem.parse::<u32>() {
            Ok(n) if n < Half::SPLIT => Half::Design,
            _ => Half::Report,
        }
    }
}

/// Size bins of the recall table, px (`max(w, h)` of the labelled box).
pub const SIZE_BINS: [(&str, u32, u32); 3] =
    [("<24", 0, 24), ("24-40", 24, 41), (">40", 41, u32::MAX)];

/// Counts of one method over a set of frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Frames evaluated.
    pub frames: usize,
    /// Red signs labelled (in scope), and of them found, by category name (and "red").
    pub signs: BTreeMap<String, (usize, usize)>,
    /// Red signs labelled and found by size bin.
    pub by_size: BTreeMap<String, (usize, usize)>,
    /// Red signs of at least 20 px: labelled, found.
    pub target: (usize, usize),
    /// Detections matching no labelled sign.
    pub false_detections: usize,
    /// Found red signs with a class, and of them the right class.
    pub classified: (usize, usize),
    /// Detections in frames without any labelled sign.
    pub false_in_empty_frames: usize,
}

/// The outcome of one frame: which labelled signs were found (index of the detection) and
/// which detections were false.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMatch {
    /// For each labelled sign of the frame, the detection that found it.
    pub found: Vec<Option<usize>>,
    /// For each detection, true when it overlaps no labelled sign.
    pub false_detection: Vec<bool>,
}

/// Matches one frame's detections with its labelled signs (see the module docs).
pub fn match_frame(gt: &[&GtSign], dets: &[Detection]) -> FrameMatch {
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score).then(a.cmp(&b)));
    let mut found = vec![None; gt.len()];
    let mut false_detection = vec![false; dets.len()];
    for &d in &order {
        let b = dets[d].bbox();
        let best = (0..gt.len())
            .filter(|&g| found[g].is_none())
            .map(|g| (super::iou(b, gt[g].bbox), g))
            .filter(|&(v, _)| v >= 0.5)
            .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        match best {
            Some((_, g)) => found[g] = Some(d),
            None => {
                // Not false when it lies on a labelled sign (taken, or out of scope).
                false_detection[d] = !gt.iter().any(|s| super::iou(b, s.bbox) >= 0.5)
            }
        }
    }
    FrameMatch {
        found,
        false_detection,
    }
}

impl Tally {
    /// Adds one frame: its labelled signs (all categories) and the method's detections.
    pub fn add(&mut self, gt: &[&GtSign], dets: &[Detection]) -> FrameMatch {
        let m = match_frame(gt, dets);
        self.frames += 1;
        for (g, f) in gt.iter().zip(&m.found) {
            if !is_red(g.class_id) {
                continue;
            }
            let hit = f.is_some() as usize;
            for key in [Category::of(g.class_id).name(), "red"] {
                let e = self.signs.entry(key.to_string()).or_default();
                e.0 += 1;
                e.1 += hit;
            }
            let s = g.size();
            for (name, lo, hi) in SIZE_BINS {
                if (lo..hi).contains(&s) {
                    let e = self.by_size.entry(name.to_string()).or_default();
                    e.0 += 1;
                    e.1 += hit;
                }
            }
            if s >= 20 {
                self.target.0 += 1;
                self.target.1 += hit;
            }
            if let Some(d) = f {
                if let Some(c) = &dets[*d].class {
                    self.classified.0 += 1;
                    self.classified.1 += (c.class_id == g.class_id) as usize;
                }
            }
        }
        let falses = m.false_detection.iter().filter(|&&f| f).count();
        self.false_detections += falses;
        if gt.is_empty() {
            self.false_in_empty_frames += falses;
        }
        m
    }

    /// Red signs found, of labelled.
    pub fn red(&self) -> (usize, usize) {
        self.signs.get("red").copied().unwrap_or_default()
    }

    /// Recall of the red signs (0 without any).
    pub fn recall(&self) -> f64 {
        ratio(self.red().1, self.red().0)
    }

    /// False detections a frame.
    pub fn false_per_frame(&self) -> f64 {
        ratio(self.false_detections, self.frames)
    }

    /// found / (found + false).
    pub fn precision(&self) -> f64 {
        let f = self.red().1;
        ratio(f, f + self.false_detections)
    }

    /// Top-1 class among the found red signs (unclassified ones count as wrong).
    pub fn top1(&self) -> f64 {
        ratio(self.classified.1, self.red().1)
    }

    /// (Feature `eval`.) The JSON object of the layout.
    #[cfg(feature = "eval")]
    pub fn to_json(&self) -> serde_json::Value {
        let table = |m: &BTreeMap<String, (usize, usize)>| {
            m.iter()
                .map(|(k, &(n, f))| {
                    (
                        k.clone(),
                        serde_json::json!({"signs": n, "found": f, "recall": ratio(f, n)}),
                    )
                })
                .collect::<serde_json::Map<_, _>>()
        };
        serde_json::json!({
            "frames": self.frames,
            "signs": self.red().0,
            "found": self.red().1,
            "recall": self.recall(),
            "false_per_frame": self.false_per_frame(),
            "precision": self.precision(),
            "classified": self.classified.0,
            "top1": self.top1(),
            "target_20px": {"signs": self.target.0, "found": self.target.1,
                            "recall": ratio(self.target.1, self.target.0)},
            "false_in_empty_frames": self.false_in_empty_frames,
            "by_category": table(&self.signs),
            "by_size": table(&self.by_size),
        })
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// The table of `vv signs eval`: one block per half, the methods side by side.
pub fn table(rows: &[(&str, &str, &Tally)]) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "| {:<7} | {:<9} | {:>6} | {:>5} | {:>6} | {:>9} | {:>7} | {:>10} | {:>5} | {:>11} | {:>11} | {:>11} | {:>11} | {:>11} |\n",
        "half", "method", "frames", "signs", "recall", "false/frm", "precis.", ">=20px rec", "top-1",
        "prohibitory", "danger", "other red", "<24 px", "24-40 / >40"
    ));
    s.push_str(&format!("|{}|\n", ["---"; 14].join("|")));
    for (half, method, t) in rows {
        let cell = |m: &BTreeMap<String, (usize, usize)>, k: &str| {
            let (n, f) = m.get(k).copied().unwrap_or_default();
            format!("{f}/{n}")
        };
        s.push_str(&format!(
            "| {:<7} | {:<9} | {:>6} | {:>5} | {:>5.1}% | {:>9.2} | {:>6.1}% | {:>9.1}% | {:>4.1}% | {:>11} | {:>11} | {:>11} | {:>11} | {:>11} |\n",
            half,
            method,
            t.frames,
            t.red().0,
            100.0 * t.recall(),
            t.false_per_frame(),
            100.0 * t.precision(),
            100.0 * ratio(t.target.1, t.target.0),
            100.0 * t.top1(),
            cell(&t.signs, "prohibitory"),
            cell(&t.signs, "danger"),
            cell(&t.signs, "other"),
            cell(&t.by_size, "<24"),
            format!("{} {}", cell(&t.by_size, "24-40"), cell(&t.by_size, ">40")),
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(shape: super::super::Shape, score: f64) -> Detection {
        Detection {
            x: 0,
            y: 0,
            size: 20,
            shape,
            channel: super::super::Channel::Red,
            score,
            class: None,
        }
    }

    #[test]
    fn mined_non_signs_are_taken_in_turns_from_each_shape() {
        use super::super::Shape::*;
        // Many high-scoring discs, few rings and triangles; turns in the declared order
        // (Circle, TriangleUp, TriangleDown, Disc).
        let mut props: Vec<Detection> = (0..10).map(|k| det(Disc, 0.9 - 0.01 * k as f64)).collect();
        props.push(det(Circle, 0.4));
        props.push(det(Circle, 0.5));
        props.push(det(TriangleUp, 0.3));
        let got = take_by_shape(props.clone(), 5);
        let shapes: Vec<_> = got.iter().map(|d| (d.shape, d.score)).collect();
        assert_eq!(
            shapes,
            vec![
                (Circle, 0.5),
                (TriangleUp, 0.3),
                (Disc, 0.9),
                (Circle, 0.4),
                (Disc, 0.89)
            ]
        );
        // Fewer than asked: all of them, each once.
        assert_eq!(take_by_shape(props.clone(), 100).len(), props.len());
        assert!(take_by_shape(props, 0).is_empty());
    }

    #[test]
    fn warped_crops_keep_their_box_inside_and_are_reproducible() {
        use rand::SeedableRng;
        let img = crate::Image::<[u8; 3]>::from_fn(60, 50, |x, y| {
            [(x * 4) as u8, (y * 5) as u8, ((x + y) * 2) as u8]
        })
        .unwrap();
        let roi = (10, 8, 50, 44);
        let mut a = rand_pcg::Pcg64::seed_from_u64(3);
        let mut b = rand_pcg::Pcg64::seed_from_u64(3);
        for _ in 0..50 {
            let (wa, ra) = super::super::linear::warped(&img, roi, &mut a).unwrap();
            let (wb, rb) = super::super::linear::warped(&img, roi, &mut b).unwrap();
            assert_eq!((wa.as_slice(), ra), (wb.as_slice(), rb));
            assert_eq!(wa.dimensions(), img.dimensions());
            assert!(
                ra.0 < ra.2 && ra.1 < ra.3 && ra.2 <= 60 && ra.3 <= 50,
                "{ra:?}"
            );
            // Near the original box: the warp is a few degrees and about 10% of scale.
            let (cx, cy) = ((ra.0 + ra.2) as i32 / 2, (ra.1 + ra.3) as i32 / 2);
            assert!((cx - 30).abs() <= 1 && (cy - 26).abs() <= 1, "{ra:?}");
            let side = (ra.2 - ra.0) as f64 / 40.0;
            assert!((0.85..=1.2).contains(&side), "{ra:?}");
        }
        assert!(super::super::linear::warped(&img, (10, 8, 61, 44), &mut a).is_err());
        assert!(super::super::linear::warped(&img, (10, 8, 10, 44), &mut a).is_err());
    }

    #[test]
    fn gt_lines_parse_and_bad_lines_are_named() {
        let g = parse_gt("00300.jpg;680;430;710;458;25\n\n00301.jpg;1;2;3;4;2\n").unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].bbox, (680, 430, 711, 459));
        assert_eq!(g[0].size(), 31);
        assert_eq!(
            parse_gt("a.jpg;1;2;3;4;5\nb.jpg;1;2;x;4;5").unwrap_err().0,
            2
        );
        assert_eq!(parse_gt("a.jpg;1;2;3;4").unwrap_err().0, 1);
        assert_eq!(parse_gt("a.jpg;5;2;3;4;1").unwrap_err().0, 1);
    }

    #[test]
    fn categories_and_halves() {
        assert_eq!(Category::of(2), Category::Prohibitory);
        assert_eq!(Category::of(25), Category::Danger);
        assert_eq!(Category::of(38), Category::Mandatory);
        assert!(is_red(13) && is_red(14) && is_red(17) && !is_red(12) && !is_red(38));
        assert_eq!(Half::of("00449.jpg"), Half::Design);
        assert_eq!(Half::of("00450.jpg"), Half::Report);
    }
}

/// The frames of a folder with their labelled signs: every `.jpg`, `.jpeg`, `.png` or
/// `.ppm` file, sorted by name (frames without a row in `gt` have no sign). A `gt` row
/// naming a file that is not in the folder is an error.
pub fn frames_of(dir: &Path, gt: &[GtSign]) -> Result<Vec<(String, Vec<GtSign>)>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
    let mut names: Vec<String> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| {
            let l = n.to_ascii_lowercase();
            [".jpg", ".jpeg", ".png", ".ppm"]
                .iter()
                .any(|x| l.ends_with(x))
        })
        .collect();
    names.sort();
    if names.is_empty() {
        return Err(Error::Io(format!(
            "{}: no frame (jpg, png, ppm)",
            dir.display()
        )));
    }
    let mut by_file: BTreeMap<&str, Vec<GtSign>> = BTreeMap::new();
    for g in gt {
        by_file.entry(g.file.as_str()).or_default().push(g.clone());
    }
    if let Some(missing) = by_file
        .keys()
        .find(|f| names.binary_search_by(|n| n.as_str().cmp(f)).is_err())
    {
        return Err(Error::Io(format!(
            "the ground truth names {missing}, which is not in {}",
            dir.display()
        )));
    }
    Ok(names
        .into_iter()
        .map(|n| {
            let g = by_file.remove(n.as_str()).unwrap_or_default();
            (n, g)
        })
        .collect())
}

/// Checks that every labelled box lies inside its `w x h` frame (an error naming the sign).
pub fn check_boxes(gt: &[GtSign], w: u32, h: u32) -> Result<()> {
    for g in gt {
        if g.bbox.2 > w || g.bbox.3 > h {
            return Err(Error::invalid(
                "gt",
                format!(
                    "{}: the box {:?} of class {} is outside the {w}x{h} frame",
                    g.file, g.bbox, g.class_id
                ),
            ));
        }
    }
    Ok(())
}

/// The tallies of a run: per half and over all frames, one per method.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// The design half, per method (in the order the methods were given).
    pub design: Vec<Tally>,
    /// The report half.
    pub report: Vec<Tally>,
    /// All frames.
    pub all: Vec<Tally>,
}

impl Summary {
    /// A summary of `methods` methods.
    pub fn new(methods: usize) -> Summary {
        Summary {
            design: vec![Tally::default(); methods],
            report: vec![Tally::default(); methods],
            all: vec![Tally::default(); methods],
        }
    }

    /// Adds one frame's detections of method `m`.
    pub fn add(&mut self, m: usize, file: &str, gt: &[GtSign], dets: &[Detection]) -> FrameMatch {
        let refs: Vec<&GtSign> = gt.iter().collect();
        match Half::of(file) {
            Half::Design => self.design[m].add(&refs, dets),
            Half::Report => self.report[m].add(&refs, dets),
        };
        self.all[m].add(&refs, dets)
    }

    /// The table of every half that has frames, the methods named by `names`.
    pub fn table(&self, names: &[&str]) -> String {
        let mut rows = Vec::new();
        for (half, ts) in [
            ("design", &self.design),
            ("report", &self.report),
            ("all", &self.all),
        ] {
            for (n, t) in names.iter().zip(ts.iter()) {
                if t.frames > 0 {
                    rows.push((half, *n, t));
                }
            }
        }
        table(&rows)
    }
}

/// How `vv signs db` mines entries with the detector: its [`proposals`] (at
/// [`MINING_IOU`](super::MINING_IOU)) on the admitted
/// frames that overlap no labelled sign (IoU < 0.3) become [`BACKGROUND`](super::linear::BACKGROUND) entries, the
/// `per_frame` best by correlation, and those that found a sign (IoU >= 0.5) become entries
/// of its class (the boxes the detector really gives).
///
/// [`proposals`]: super::SignDetector::proposals
pub struct Miner<'a> {
    /// The context the detector runs on.
    pub ctx: &'a crate::Context,
    /// The detector.
    pub detector: &'a super::SignDetector,
    /// Most negatives a frame ([`MINED_PER_FRAME`] by default in `vv signs db`).
    pub per_frame: usize,
}

/// At most `n` of `props`, taken in turns from each shape (the best-scoring left of each,
/// shapes in the order [`Shape`](super::Shape) declares them): a shape with many
/// high-scoring places (discs on red clutter) does not crowd the others out of the mined
/// non-signs. Against the best 30 of all shapes, with rings and triangles only and the
/// sign probability 0.85: design-half false detections a frame 0.08 -> 0.04, report half
/// 0.09 -> 0.06 with one sign fewer found (67.3% of those >= 20 px).
fn take_by_shape(mut props: Vec<Detection>, n: usize) -> Vec<Detection> {
    props.sort_by(|a, b| b.score.total_cmp(&a.score));
    // Each proposal's rank within its shape; turn k takes every shape's rank k.
    let mut seen = std::collections::HashMap::<super::Shape, usize>::new();
    let mut ranked: Vec<(usize, Detection)> = props
        .into_iter()
        .map(|d| {
            let r = seen.entry(d.shape).or_default();
            *r += 1;
            (*r, d)
        })
        .collect();
    ranked.sort_by_key(|(r, d)| (*r, d.shape as u8));
    ranked.into_iter().take(n).map(|(_, d)| d).collect()
}

/// `b` clamped to a `w x h` frame.
fn clamp_box(b: (u32, u32, u32, u32), w: u32, h: u32) -> (u32, u32, u32, u32) {
    (b.0.min(w - 1), b.1.min(h - 1), b.2.min(w), b.3.min(h))
}

/// A crop of `frame` around `b` with a margin of `m` px each side (clamped), as a database
/// row: the crop and the row's text after the file name.
fn crop_row(
    frame: &crate::Image<[u8; 3]>,
    b: (u32, u32, u32, u32),
    m: u32,
    class_id: u32,
) -> Result<(crate::Image<[u8; 3]>, String)> {
    let (x0, y0) = (b.0.saturating_sub(m), b.1.saturating_sub(m));
    let (x1, y1) = ((b.2 + m).min(frame.width()), (b.3 + m).min(frame.height()));
    let crop = crate::Image::from_fn(x1 - x0, y1 - y0, |x, y| frame.get(x0 + x, y0 + y).unwrap())?;
    let row = format!(
        "{};{};{};{};{};{};{}",
        x1 - x0,
        y1 - y0,
        b.0 - x0,
        b.1 - y0,
        b.2.min(x1) - 1 - x0,
        b.3.min(y1) - 1 - y0,
        class_id
    );
    Ok((crop, row))
}

/// The header line of a GTSRB-format label file.
const LABELS_HEADER: &str = "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\n";

/// Saves the [`crop_row`] crop of box `b` (margin `m`, class `class_id`) of `frame` as
/// `out/name` and appends its label row to `labels`.
fn save_entry(
    frame: &crate::Image<[u8; 3]>,
    b: (u32, u32, u32, u32),
    m: u32,
    class_id: u32,
    out: &Path,
    name: &str,
    labels: &mut String,
) -> Result<()> {
    let (crop, row) = crop_row(frame, b, m, class_id)?;
    crop.save(out.join(name))?;
    labels.push_str(&format!("{name};{row}\n"));
    Ok(())
}

/// Writes a GTSRB-format database folder at `out`: a PNG crop of every labelled sign of the
/// frames `admit` accepts (the box with a margin of 10% of its size each side, at least
/// 2 px, clamped to the frame, the sign's box as the ROI), the mined non-signs when a
/// [`Miner`] is given, then the entries of the GTSRB-format folder `with`, copied with
/// their rows. Returns the number of entries.
pub fn write_database(
    dir: &Path,
    frames: &[(String, Vec<GtSign>)],
    admit: impl Fn(&str) -> bool,
    mine: Option<&Miner>,
    with: Option<&Path>,
    out: &Path,
) -> Result<usize> {
    let io = |p: &Path, e: std::io::Error| Error::Io(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(out.join("gtsdb")).map_err(|e| io(out, e))?;
    std::fs::create_dir_all(out.join("negatives")).map_err(|e| io(out, e))?;
    std::fs::create_dir_all(out.join("proposals")).map_err(|e| io(out, e))?;
    let mut csv = String::from(LABELS_HEADER);
    let mut mined = String::from(LABELS_HEADER);
    let mut n = 0;
    for (file, signs) in frames.iter().filter(|(f, _)| admit(f)) {
        if signs.is_empty() && mine.is_none() {
            continue;
        }
        let frame = crate::Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        check_boxes(signs, frame.width(), frame.height())?;
        let stem = file.rsplit_once('.').map(|p| p.0).unwrap_or(file);
        for (k, g) in signs.iter().enumerate() {
            let name = format!("gtsdb/{stem}_{k}.png");
            let m = (g.size() / 10).max(2);
            save_entry(&frame, g.bbox, m, g.class_id, out, &name, &mut csv)?;
            n += 1;
        }
        if let Some(m) = mine {
            let (mut props, _) = m.detector.proposals_at(m.ctx, &frame, super::MINING_IOU)?;
            // Proposals that found a sign are entries of its class too: the boxes the
            // detector really gives, a little off the labelled one.
            let mut k = 0;
            for d in &props {
                let b = clamp_box(d.bbox(), frame.width(), frame.height());
                let Some(g) = signs.iter().find(|g| super::iou(b, g.bbox) >= 0.5) else {
                    continue;
                };
                let name = format!("proposals/{stem}_{k}.png");
                k += 1;
                let m = ((b.2 - b.0) / 4).max(2);
                save_entry(&frame, b, m, g.class_id, out, &name, &mut mined)?;
                n += 1;
            }
            props.retain(|d| signs.iter().all(|g| super::iou(d.bbox(), g.bbox) < 0.3));
            for (k, d) in take_by_shape(props, m.per_frame).iter().enumerate() {
                let b = clamp_box(d.bbox(), frame.width(), frame.height());
                let name = format!("negatives/{stem}_{k}.png");
                let m = ((b.2 - b.0) / 4).max(2);
                save_entry(
                    &frame,
                    b,
                    m,
                    super::linear::BACKGROUND,
                    out,
                    &name,
                    &mut mined,
                )?;
                n += 1;
            }
        }
    }
    if let Some(w) = with {
        let src = w.join("labels.csv");
        let text = std::fs::read_to_string(&src).map_err(|e| io(&src, e))?;
        for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
            let f: Vec<&str> = line.split(';').collect();
            if f.len() < 8 {
                return Err(Error::Io(format!(
                    "{}: malformed row {line:?}",
                    src.display()
                )));
            }
            let name = format!("gtsrb/{}", f[0]);
            let to = out.join(&name);
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
            }
            std::fs::copy(w.join(f[0]), &to).map_err(|e| io(&w.join(f[0]), e))?;
            csv.push_str(&format!("{name};{}\n", f[1..8].join(";")));
            n += 1;
        }
    }
    let p = out.join("labels.csv");
    crate::write_atomic(&p, csv.as_bytes())?;
    if mine.is_some() {
        crate::write_atomic(out.join(MINED_FILE), mined.as_bytes())?;
    }
    Ok(n)
}

/// The rows the [`Miner`] wrote (same format as `labels.csv`): training samples of the
/// learned classifier, not entries of the correlation classifier.
pub const MINED_FILE: &str = "mined.csv";

/// The non-signs mined a frame by default (`vv signs db --negatives`). On the design
/// half's two folds (a database built on each, run on the other), at sign probability
/// 0.7: 30 gave 75.2% of the red signs at 0.26 false detections a frame, 60 gave 71.3% at
/// 0.09 and 74.8% at 0.19 (probability 0.5), 120 gave 72.8% at 0.21 (probability 0.5).
pub const MINED_PER_FRAME: usize = 60;

/// How the learned classifier is trained (see [`train_classifier_with`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Training {
    /// SGD passes over the samples.
    pub epochs: usize,
    /// The L2 penalty.
    pub lambda: f64,
    /// The class balance, in 0..=1 (see
    /// [`LinearClassifier::train_with`](super::linear::LinearClassifier::train_with)).
    pub balance: f64,
    /// Warped variants of each labelled crop ([`warped`](super::linear::warped)), added to
    /// its [`JITTERS`](super::linear::JITTERS). Measured on GTSDB's report half, two
    /// stages (both on the whole descriptor, before the first stage was limited to the
    /// box's values), the sign probability fitted on the design half each time (the rule of
    /// [`SignParams::sign_probability`](super::SignParams::sign_probability)): 0 warps gave
    /// 66.3% of the signs >= 20 px at 0.11 false detections a frame (threshold 0.7), 9 gave
    /// 70.3% at 0.09 (threshold 0.85).
    pub warps: usize,
    /// Train the pictogram stage too
    /// ([`LinearClassifier::train_two_stage`](super::linear::LinearClassifier::train_two_stage)):
    /// top-1 of the found on the report half (no warps, threshold 0.6) 80.9% with one
    /// stage, 91.2% with two.
    pub two_stage: bool,
}

impl Default for Training {
    fn default() -> Self {
        Training {
            epochs: 30,
            lambda: super::linear::TRAIN_LAMBDA,
            balance: super::linear::TRAIN_BALANCE,
            warps: 9,
            two_stage: true,
        }
    }
}

impl Training {
    /// The samples of labelled crops (`rows`: each at every jitter, plus [`Training::warps`]
    /// warped variants, drawn from `seed`) and of mined rows (`mined`: as they are).
    pub fn samples(
        &self,
        rows: &[super::LabelledImage],
        mined: &[super::LabelledImage],
        seed: u64,
    ) -> Result<Vec<(u32, Vec<f64>)>> {
        use super::linear::{descriptor, jitter, warped, JITTERS};
        use rand::SeedableRng;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x5157);
        let mut samples = Vec::new();
        for r in rows {
            let (w, h) = r.image.dimensions();
            for j in JITTERS {
                samples.push((r.class_id, descriptor(&r.image, jitter(r.roi, j, w, h))?));
            }
            for v in 0..self.warps {
                let (img, roi) = warped(&r.image, r.roi, &mut rng)?;
                let (w, h) = img.dimensions();
                let b = jitter(roi, JITTERS[v % JITTERS.len()], w, h);
                samples.push((r.class_id, descriptor(&img, b)?));
            }
        }
        for r in mined {
            samples.push((r.class_id, descriptor(&r.image, r.roi)?));
        }
        Ok(samples)
    }

    /// The classifier trained on `samples` with shuffles drawn from `seed`.
    pub fn fit(
        &self,
        samples: &[(u32, Vec<f64>)],
        seed: u64,
    ) -> Result<super::linear::LinearClassifier> {
        use super::linear::LinearClassifier;
        if self.two_stage {
            LinearClassifier::train_two_stage(samples, self.epochs, seed, self.lambda, self.balance)
        } else {
            LinearClassifier::train_with(samples, self.epochs, seed, self.lambda, self.balance)
        }
    }
}

/// Trains the learned classifier on a database folder with the default [`Training`].
pub fn train_classifier(db_dir: &Path, seed: u64) -> Result<super::linear::LinearClassifier> {
    train_classifier_with(db_dir, seed, &Training::default())
}

/// Trains the learned classifier on a database folder: every row of `labels.csv` at each
/// of the [`JITTERS`](super::linear::JITTERS) and in warped variants, every row of
/// [`MINED_FILE`] (mined non-signs and detector boxes on signs) as it is; seed `seed`.
pub fn train_classifier_with(
    db_dir: &Path,
    seed: u64,
    training: &Training,
) -> Result<super::linear::LinearClassifier> {
    let rows = super::load_rows(db_dir)?;
    let mined = if db_dir.join(MINED_FILE).exists() {
        super::load_rows_from(db_dir, MINED_FILE)?
    } else {
        Vec::new()
    };
    training.fit(&training.samples(&rows, &mined, seed)?, seed)
}

/// The hard non-signs mined a frame by default (`vv signs db --hard`), in the second round of
/// training (see [`train_in_two_rounds`]); the probability threshold binds first (about 120 a
/// fold of the design half, 40 a frame at most).
pub const HARD_PER_FRAME: usize = 40;

/// Least sign probability of a hard non-sign (see [`mine_hard_negatives`] and
/// [`train_in_two_rounds`]).
pub const HARD_PROBABILITY: f64 = 0.3;

/// The second round of the learned classifier's training (bootstrapping, as Dalal and
/// Triggs train their people detector): over the frames `admit` accepts, the detector's
/// [`proposals`] (the ones [`detect`] classifies) that overlap no labelled sign
/// (IoU < 0.3) and that `classifier` takes for a sign with probability at least `least`
/// become [`BACKGROUND`](super::linear::BACKGROUND) entries in `hard/`, the `per_frame`
/// most probable of each frame. Their rows are added to [`MINED_FILE`] (written
/// atomically); retrain with [`train_classifier_with`]. Returns the number of entries.
///
/// The first round mines non-signs by correlation only ([`Miner`]): the places the
/// classifier confuses with signs are often not among them.
///
/// [`proposals`]: super::SignDetector::proposals
/// [`detect`]: super::SignDetector::detect
#[allow(clippy::too_many_arguments)]
pub fn mine_hard_negatives(
    ctx: &crate::Context,
    detector: &super::SignDetector,
    classifier: &super::linear::LinearClassifier,
    dir: &Path,
    frames: &[(String, Vec<GtSign>)],
    admit: impl Fn(&str) -> bool,
    least: f64,
    per_frame: usize,
    out: &Path,
) -> Result<usize> {
    if !(0.0..=1.0).contains(&least) {
        return Err(Error::invalid(
            "least",
            format!("a probability in 0..=1, got {least}"),
        ));
    }
    let io = |p: &Path, e: std::io::Error| Error::Io(format!("{}: {e}", p.display()));
    let mined_path = out.join(MINED_FILE);
    let mut mined = match std::fs::read_to_string(&mined_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => LABELS_HEADER.to_string(),
        Err(e) => return Err(io(&mined_path, e)),
    };
    std::fs::create_dir_all(out.join("hard")).map_err(|e| io(out, e))?;
    let mut n = 0;
    for (file, signs) in frames.iter().filter(|(f, _)| admit(f)) {
        let frame = crate::Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        check_boxes(signs, frame.width(), frame.height())?;
        let (props, _) = detector.proposals(ctx, &frame)?;
        let mut hard = Vec::new();
        for d in &props {
            let b = clamp_box(d.bbox(), frame.width(), frame.height());
            if signs.iter().any(|g| super::iou(b, g.bbox) >= 0.3) {
                continue;
            }
            if let Some((_, p)) = classifier.classify_box(&frame, b, least)? {
                hard.push((p, b));
            }
        }
        // The most probable first; equal ones in proposal order.
        hard.sort_by(|a, b| b.0.total_cmp(&a.0));
        let stem = file.rsplit_once('.').map(|p| p.0).unwrap_or(file);
        for (k, (_, b)) in hard.into_iter().take(per_frame).enumerate() {
            let name = format!("hard/{stem}_{k}.png");
            let m = ((b.2 - b.0) / 4).max(2);
            save_entry(
                &frame,
                b,
                m,
                super::linear::BACKGROUND,
                out,
                &name,
                &mut mined,
            )?;
            n += 1;
        }
    }
    crate::write_atomic(&mined_path, mined.as_bytes())?;
    Ok(n)
}

/// The learned classifier of the database at `out` in two rounds: trained on what
/// [`write_database`] wrote, then again with the hard non-signs that classifier lets
/// through on the frames `admit` accepts ([`mine_hard_negatives`], at
/// [`HARD_PROBABILITY`], at most `per_frame` a frame; 0: one round). Returns the classifier
/// and the number of hard non-signs.
///
/// On the design half's two folds (a database built on each, run on the other; 202 red
/// signs, 150 frames) with [`MAX_CANDIDATES`](super::MAX_CANDIDATES) 128: one round found
/// 166 signs at 0.407 false detections a frame, two rounds (40 a frame, about 120 hard
/// non-signs a fold) 167 at 0.233. Hard non-signs at probability 0.1 (about 400 a fold):
/// 164 at 0.207.
#[allow(clippy::too_many_arguments)]
pub fn train_in_two_rounds(
    ctx: &crate::Context,
    detector: &super::SignDetector,
    dir: &Path,
    frames: &[(String, Vec<GtSign>)],
    admit: impl Fn(&str) -> bool,
    per_frame: usize,
    out: &Path,
    training: &Training,
) -> Result<(super::linear::LinearClassifier, usize)> {
    let first = train_classifier_with(out, 1, training)?;
    if per_frame == 0 {
        return Ok((first, 0));
    }
    let n = mine_hard_negatives(
        ctx,
        detector,
        &first,
        dir,
        frames,
        admit,
        HARD_PROBABILITY,
        per_frame,
        out,
    )?;
    Ok((train_classifier_with(out, 1, training)?, n))
}
