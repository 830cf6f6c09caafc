//! IVVI's traffic-sign detector and classifier (seed 002, Section 6), fitted on real road
//! scenes (GTSDB, see [`eval`]).
//!
//! ```no_run
//! use vehicle_vision::pipelines::signs::{SignDatabase, SignDetector, SignParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A folder written by `vv signs db` (crops, mined non-signs, the learned classifier).
//! let db = SignDatabase::load("signs-db")?;
//! let det = SignDetector::new(SignParams::default())?;
//! let frame = Image::<[u8; 3]>::open_rgb("00450.jpg")?;
//! for d in det.detect(&ctx, &frame, Some(&db))? {
//!     println!("{:?} at {:?}: class {:?}", d.shape, d.bbox(), d.class.map(|c| c.class_id));
//! }
//! # Ok(())
//! # }
//! ```
//!
//! The stages, the paper's first, with what was added and why (figures on GTSDB's design
//! half, where they were fitted):
//!
//! 1. **Colour.** [`grey_world`] white balance (added: dusk and overcast frames turn blue
//!    and their dim red borders magenta; without it the report-half recall falls from 62%
//!    to 55%), then the paper's HSI red enhancement (`red_enhance` kernel: the saturation
//!    where the hue is within ±36° of red and the saturation at least 25), reduced to half
//!    and quarter resolution (`pyr_down`). The paper's normalised-RGB alternative is
//!    [`RedSpace::NormalisedRgb`].
//! 2. **Regions** (added, for speed): the 8-connected components of the dilated gate mask
//!    (half-resolution red at least [`SignParams::gate`]) give [`Region`]s; every sign has
//!    red, so the correlation need not run over the whole frame.
//! 3. **Models.** Circles, triangles pointing up and down, with a Gaussian cross-section at
//!    the border ([`model`]), 12 sizes of 20..=136 px on the frame: those up to
//!    [`QUARTER_FROM`] on the half-resolution map, larger ones on the quarter-resolution
//!    one; `TM_CCOEFF_NORMED` on each region (all regions and models in one submission).
//!    The CPU reference scores exactly only the windows whose score bound reaches the
//!    detection threshold ([`match_templates_above`]): the same peaks, in a fraction of
//!    the time.
//! 4. **Suppression across shapes and sizes.** A part of a large sign matches a small model
//!    well (a triangle's corner, an arc of a ring), which is why the paper takes large
//!    models first; here each shape keeps its distinct places ([`proposals`]), and shapes
//!    and sizes then compete by the classifier's confidence ([`suppress_by`]); without a
//!    database by correlation plus a bonus for size ([`suppress`]).
//! 5. **Verification and classification.** With a learned classifier in the database
//!    ([`linear`]: HOG and colour, a softmax over the kinds of sign and "not a sign", then
//!    one over the classes on the pictogram, trained by `vv signs db` on the design half
//!    with mined non-signs, then again with the hard non-signs the first classifier let
//!    through: [`eval::train_in_two_rounds`]), a proposal is kept when the
//!    probability that it is a sign reaches [`SignParams::sign_probability`]; proposals whose
//!    class has the shape of their model ([`class_shapes`]) win their place first, the others
//!    (at [`SignParams::other_shape_probability`]) only where none of those is: a dim ring
//!    is often matched best by a triangle, and dropping those lost about one red sign in
//!    fourteen of the design half. Without
//!    one, the paper's classifier: the grey patch reduced by area averaging to [`PATCH`]²
//!    and correlated with every database entry ([`ENTRY`]², ± [`SHIFT`] px) in one
//!    submission; it has no "not a sign" class, so a proposal is kept only when its class
//!    has the shape of its model.
//!
//! Kernels run on the chosen backend and give the same bits everywhere; the regions, the
//! suppression and the learned classifier are host code (the same on every backend).
//! Three submissions a frame: colour, correlations, and (the paper's classifier) patches.
//!
//! **Speed supervisor.** Given the recognised signs and the vehicle's speed, it reports a
//! speed over the last limit seen and a warning sign passed while above a threshold speed.
//!
//! [`proposals`]: SignDetector::proposals
//! [`match_templates_above`]: crate::cpu::correlation::match_templates_above

pub mod baseline;
pub mod eval;
pub mod linear;

use crate::correlation::{find_peaks, Method, Template, SCORE_ONE};
use crate::cpu::color::RedParams;
use crate::{Context, Error, Image, Result};
use std::path::Path;

/// The side of a database entry, px.
pub const ENTRY: u32 = 32;
/// How far an entry may shift over the candidate patch, px (each way).
pub const SHIFT: u32 = 2;
/// The side of the candidate patch, px.
pub const PATCH: u32 = ENTRY + 2 * SHIFT;

/// A model's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Shape {
    /// A circular border (prohibition, speed limits, end of prohibition).
    Circle,
    /// A triangle pointing up (warning signs).
    TriangleUp,
    /// A triangle pointing down (yield).
    TriangleDown,
    /// A filled red disc (no entry; the octagonal stop sign is near enough): its model is
    /// the whole disc, which a ring model does not fit.
    Disc,
}

/// Which image a model was correlated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// The red-enhanced image.
    Red,
    /// The achromatic mask.
    Achromatic,
}

/// Detector and classifier parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SignParams {
    /// Model sides on the frame, px (each within 16..=256; the models are drawn at half
    /// this side, for the half-resolution red map, so odd sides round down).
    pub sizes: Vec<u32>,
    /// Border thickness as a fraction of the side.
    pub border: f64,
    /// Gaussian sigma of the border's fuzzy edges as a fraction of the side.
    pub sigma: f64,
    /// Least normalised correlation of a detection, in (0, 1].
    pub detect_threshold: f64,
    /// Least correlation of a classification by the paper's correlation classifier, in
    /// (0, 1]; below it the sign is rejected.
    pub class_threshold: f64,
    /// Least probability that a proposal is a sign (`1 - P(not a sign)`) by the learned
    /// classifier, in (0, 1]; below it the proposal is rejected. The default, 0.6, is the
    /// lowest of 0.5, 0.6, 0.7, 0.8 with at most 0.2 false detections a frame on GTSDB's
    /// design half run by databases that never saw its frames (`vv signs db --half
    /// design-even` run on `--half design-odd` and the other way round, summed): 0.5 gave
    /// 77.7% of the red signs at 0.27, 0.6 75.7% at 0.19, 0.7 75.2% at 0.16. (Frames the
    /// classifier was trained on make no such test: on them the old rule, at most 0.1 on
    /// the whole design half, chose 0.7, which the two folds put at 0.26 false detections
    /// a frame with the database of that time.)
    pub sign_probability: f64,
    /// Least probability (by the learned classifier) of a proposal whose class's sign has
    /// another shape than its model ([`class_shapes`]: a dim ring matched best by a
    /// triangle, a no-entry disc by a triangle), in (0, 1]; such a proposal is kept only
    /// where no proposal whose shape agrees claims the place. `None` drops them all (the
    /// rule of the paper's correlation classifier, which cannot tell a sign from clutter
    /// and always uses it). The default, 0.95, is set by the same two folds of GTSDB's
    /// design half as [`SignParams::sign_probability`] (summed over both, 202 red signs), as
    /// the most red signs at most 0.25 false detections a frame, a margin under the issue's
    /// 0.3 for unseen frames. With [`PROPOSAL_IOU`] 0.5 (before): dropping them found 75.7%
    /// at 0.19; 0.95 77.7% at 0.23, 0.9 78.2% at 0.25, 0.8 78.7% at 0.27, 0.6 80.2% at 0.31.
    /// With 0.75: 0.95 **80.7% at 0.24**, 0.9 81.7% at 0.27.
    pub other_shape_probability: Option<f64>,
    /// The red enhancement.
    pub red: RedParams,
    /// Correlate circles with the achromatic mask too (end-of-prohibition signs).
    pub achromatic: bool,
    /// The achromatic mask's threshold, grey levels.
    pub achromatic_threshold: u32,
    /// Most detections kept.
    pub max_signs: usize,
    /// The gate: least level of the half-resolution red map where a region starts.
    pub gate: u8,
    /// Most regions correlated a frame (the largest red components).
    pub max_regions: usize,
    /// Grey-world white balance of the frame before the red enhancement (see
    /// [`grey_world`]): dusk and overcast frames turn blue, and their dim red borders turn
    /// magenta, outside the red hue window.
    pub white_balance: bool,
    /// The suppression's bonus for larger models, score units per octave of size (see
    /// [`suppress`]).
    pub size_bonus: f64,
    /// The colour space of the red enhancement: the paper's HSI (default), or normalised
    /// RGB (the paper's alternative, kept for the ablation; see [`red_normalised_rgb`]).
    pub space: RedSpace,
    /// Also correlate [`Shape::Disc`] models (filled red signs: no entry, stop). Off by
    /// default: on GTSDB (a database mined with them, sign probability 0.85) they found 13
    /// of the 19 design-half "other red" signs against 7, but 6 of 19 against 5 on the
    /// report half, where the signs >= 20 px found went from 67.3% to 68.3% (one sign);
    /// the frame took about a third longer (112 ms against 85 in one run).
    pub discs: bool,
}

/// The colour space of the red enhancement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum RedSpace {
    /// HSI: the `red_enhance` kernel (hue window, least saturation).
    Hsi,
    /// Normalised RGB on the host (`red_normalised_rgb`).
    NormalisedRgb,
}

impl Default for SignParams {
    fn default() -> Self {
        SignParams {
            sizes: vec![20, 24, 28, 34, 40, 48, 56, 68, 80, 96, 114, 136],
            border: 0.08,
            sigma: 0.035,
            detect_threshold: 0.3,
            class_threshold: 0.6,
            sign_probability: 0.6,
            other_shape_probability: Some(0.95),
            red: RedParams {
                hue_window: 18,
                sat_min: 25,
            },
            achromatic: false,
            achromatic_threshold: 30,
            max_signs: 16,
            gate: 15,
            max_regions: 32,
            white_balance: true,
            size_bonus: 0.1,
            space: RedSpace::Hsi,
            discs: false,
        }
    }
}

impl SignParams {
    /// The shapes correlated, in order: triangles up and down, rings, then discs when
    /// [`SignParams::discs`].
    pub fn shapes(&self) -> &'static [Shape] {
        const ALL: [Shape; 4] = [
            Shape::TriangleUp,
            Shape::TriangleDown,
            Shape::Circle,
            Shape::Disc,
        ];
        if self.discs {
            &ALL
        } else {
            &ALL[..3]
        }
    }

    fn check(&self) -> Result<()> {
        if self.sizes.is_empty() || self.sizes.iter().any(|&s| !(16..=256).contains(&s)) {
            return Err(Error::invalid(
                "sizes",
                "give model sides within 16..=256 px",
            ));
        }
        if self.max_signs == 0 || self.max_regions == 0 {
            return Err(Error::invalid(
                "max_signs",
                "max_signs and max_regions must be at least 1",
            ));
        }
        for (arg, v, lo, hi) in [
            ("border", self.border, 0.01, 0.5),
            ("sigma", self.sigma, 0.0, 0.5),
            ("detect_threshold", self.detect_threshold, 1e-6, 1.0),
            ("class_threshold", self.class_threshold, 1e-6, 1.0),
            ("sign_probability", self.sign_probability, 1e-6, 1.0),
            (
                "other_shape_probability",
                self.other_shape_probability.unwrap_or(1.0),
                1e-6,
                1.0,
            ),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(Error::invalid(
                    arg,
                    format!("must be within {lo}..={hi}, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// The distance (px) from `(x, y)` to the outline of `shape` inscribed in an `s`-px square,
/// negative inside.
fn signed_distance(shape: Shape, s: f64, x: f64, y: f64) -> f64 {
    let c = s / 2.0;
    match shape {
        Shape::Circle | Shape::Disc => ((x - c).powi(2) + (y - c).powi(2)).sqrt() - 0.48 * s,
        Shape::TriangleUp | Shape::TriangleDown => {
            let y = if shape == Shape::TriangleDown {
                s - y
            } else {
                y
            };
            // Equilateral, base on the bottom (y = 0.92 s), apex on the top.
            let h = 0.84 * s;
            let (top, bottom) = (0.92 * s - h, 0.92 * s);
            let half = h / 3f64.sqrt();
            let (ax, ay) = (c, top);
            let edges = [
                ((ax, ay), (c + half, bottom)),
                ((c + half, bottom), (c - half, bottom)),
                ((c - half, bottom), (ax, ay)),
            ];
            // Signed distance to a convex polygon (clockwise in image coordinates).
            let mut d = f64::MIN;
            for ((x0, y0), (x1, y1)) in edges {
                let (ex, ey) = (x1 - x0, y1 - y0);
                let len = (ex * ex + ey * ey).sqrt();
                // Outward normal of a clockwise polygon in y-down coordinates.
                let (nx, ny) = (ey / len, -ex / len);
                d = d.max((x - x0) * nx + (y - y0) * ny);
            }
            d
        }
    }
}

/// A model: the border band of `shape` in an `s x s` template, 255 on the band and falling
/// off as a Gaussian of `sigma * s` outside it, 0 far away (for [`Shape::Disc`] the band is
/// the whole disc). Host code, computed once.
pub fn model(shape: Shape, s: u32, border: f64, sigma: f64) -> Image<u8> {
    let sf = s as f64;
    let border = if shape == Shape::Disc { 1.0 } else { border };
    let (band, sg) = (border * sf, (sigma * sf).max(1e-6));
    Image::from_fn(s, s, |x, y| {
        // 3x3 supersampling of the band's distance profile.
        let mut acc = 0.0;
        for j in 0..3 {
            for i in 0..3 {
                let px = x as f64 + (i as f64 + 0.5) / 3.0;
                let py = y as f64 + (j as f64 + 0.5) / 3.0;
                let d = signed_distance(shape, sf, px, py);
                // The band lies just inside the outline: from -band to 0.
                let out = if d > 0.0 {
                    d
                } else if d < -band {
                    -band - d
                } else {
                    0.0
                };
                acc += (-(out * out) / (2.0 * sg * sg)).exp();
            }
        }
        (255.0 * acc / 9.0).round() as u8
    })
    .expect("model sides are checked")
}

/// A detected sign.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Top-left corner and side of the box, px.
    pub x: u32,
    /// See `x`.
    pub y: u32,
    /// The box's side, px.
    pub size: u32,
    /// The model's shape.
    pub shape: Shape,
    /// The image the model matched.
    pub channel: Channel,
    /// The normalised correlation of the model, in [-1, 1].
    pub score: f64,
    /// The classification, when a database was given and the best entry passed the threshold.
    pub class: Option<Classification>,
}

impl Detection {
    /// The sign's box as `(x0, y0, x1, y1)`, px (x1, y1 exclusive): the model's square for
    /// a circle, the rows the triangle covers (8% to 92% of the side) for a triangle.
    pub fn bbox(&self) -> (u32, u32, u32, u32) {
        let s = self.size;
        match self.shape {
            Shape::Circle | Shape::Disc => (self.x, self.y, self.x + s, self.y + s),
            Shape::TriangleUp | Shape::TriangleDown => (
                self.x,
                self.y + (2 * s + 12) / 25,
                self.x + s,
                self.y + (23 * s + 12) / 25,
            ),
        }
    }
}

/// Intersection over union of two boxes `(x0, y0, x1, y1)`.
pub fn iou(a: (u32, u32, u32, u32), b: (u32, u32, u32, u32)) -> f64 {
    let ix = a.2.min(b.2).saturating_sub(a.0.max(b.0)) as f64;
    let iy = a.3.min(b.3).saturating_sub(a.1.max(b.1)) as f64;
    let inter = ix * iy;
    let area = |r: (u32, u32, u32, u32)| ((r.2 - r.0) * (r.3 - r.1)) as f64;
    inter / (area(a) + area(b) - inter).max(1.0)
}

/// The classifiers of a [`SignDatabase`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Classifier {
    /// The paper's: the grey patch correlated with every entry; confidence = the best
    /// normalised correlation.
    Correlation,
    /// The HOG and colour softmax of [`linear`]; confidence = the class probability.
    Linear,
}

/// A classification result.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// The class id (GTSRB numbering for the test database).
    pub class_id: u32,
    /// The best entry's normalised correlation, in [-1, 1].
    pub confidence: f64,
    /// The index of the best entry in the database (the correlation classifier), or of the
    /// class in [`linear::LinearClassifier::classes`] of the stage that named it (the
    /// learned one: its pictogram stage where it has one).
    pub entry: usize,
    /// Which classifier decided.
    pub by: Classifier,
}

/// Integer area reduction of the `w x h` block at `(x, y)` of `img` to `out x out`: output
/// pixel `(u, v)` is the rounded mean of the source pixels with `u w / out <= x' - x <
/// (u + 1) w / out` (integer bounds, at least one pixel) and the same in y.
pub fn area_resize(img: &Image<u8>, x: u32, y: u32, w: u32, h: u32, out: u32) -> Result<Image<u8>> {
    if w == 0 || h == 0 || x + w > img.width() || y + h > img.height() || out == 0 {
        return Err(Error::invalid(
            "region",
            format!(
                "{w}x{h} at ({x}, {y}) is not a region of the {}x{} image",
                img.width(),
                img.height()
            ),
        ));
    }
    let span = |u: u32, n: u32| {
        let a = (u as u64 * n as u64 / out as u64) as u32;
        let b = (((u + 1) as u64 * n as u64 / out as u64) as u32)
            .max(a + 1)
            .min(n);
        (a.min(n - 1), b)
    };
    Image::from_fn(out, out, |u, v| {
        let (x0, x1) = span(u, w);
        let (y0, y1) = span(v, h);
        let mut s = 0u64;
        for yy in y0..y1 {
            for xx in x0..x1 {
                s += img.get(x + xx, y + yy).unwrap() as u64;
            }
        }
        let n = ((x1 - x0) * (y1 - y0)) as u64;
        ((s + n / 2) / n) as u8
    })
}

/// The database of sign patterns: [`ENTRY`]² grey patches with class ids.
#[derive(Debug, Clone)]
pub struct SignDatabase {
    entries: Vec<(u32, Template)>,
    linear: Option<linear::LinearClassifier>,
}

impl SignDatabase {
    /// A database of `(class id, grey image)`; each image is reduced to [`ENTRY`]².
    pub fn from_images(images: &[(u32, Image<u8>)]) -> Result<SignDatabase> {
        if images.is_empty() {
            return Err(Error::invalid("images", "the database has no entry"));
        }
        // The inscribed disk: the sign, not the background in the corners.
        let r2 = (ENTRY as i64 * ENTRY as i64) / 4;
        let disk = Image::from_fn(ENTRY, ENTRY, |x, y| {
            let (dx, dy) = (
                2 * x as i64 + 1 - ENTRY as i64,
                2 * y as i64 + 1 - ENTRY as i64,
            );
            (dx * dx + dy * dy <= 4 * r2) as u8
        })?;
        let entries = images
            .iter()
            .map(|(c, img)| {
                let e = equalize(&area_resize(img, 0, 0, img.width(), img.height(), ENTRY)?);
                Ok((*c, Template::new(&e, Some(&disk))?))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(SignDatabase {
            entries,
            linear: None,
        })
    }

    /// Loads a folder in GTSRB's ground-truth format: `labels.csv` (semicolon-separated,
    /// `Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId[;...]`, a header line) and
    /// the images it names; each entry is the sign's ROI (inclusive corners) in grey.
    ///
    /// Rows of class [`linear::BACKGROUND`] (mined non-signs) are not correlation entries.
    /// When the folder holds [`CLASSIFIER_FILE`] (written by `vv signs db`), the learned
    /// classifier is loaded too and [`SignDatabase::classifier`] prefers it.
    pub fn load(dir: impl AsRef<Path>) -> Result<SignDatabase> {
        let dir = dir.as_ref();
        let rows: Vec<(u32, Image<u8>)> = load_labelled(dir)?
            .into_iter()
            .filter(|r| r.0 != linear::BACKGROUND)
            .collect();
        let mut db = SignDatabase::from_images(&rows)?;
        let cf = dir.join(CLASSIFIER_FILE);
        if cf.exists() {
            let text = std::fs::read_to_string(&cf)
                .map_err(|e| Error::Io(format!("{}: {e}", cf.display())))?;
            db.linear = Some(linear::LinearClassifier::from_text(&text)?);
        }
        Ok(db)
    }

    /// The database with the learned classifier `c` (replacing any).
    pub fn with_linear(mut self, c: Option<linear::LinearClassifier>) -> SignDatabase {
        self.linear = c;
        self
    }

    /// The classifier [`classify_detections`] uses: the learned one when loaded.
    pub fn classifier(&self) -> Classifier {
        if self.linear.is_some() {
            Classifier::Linear
        } else {
            Classifier::Correlation
        }
    }

    /// The learned classifier, when loaded.
    pub fn linear(&self) -> Option<&linear::LinearClassifier> {
        self.linear.as_ref()
    }

    /// The number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when empty (never, for a constructed database).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The class id of entry `i`.
    pub fn class_of(&self, i: usize) -> Option<u32> {
        self.entries.get(i).map(|e| e.0)
    }

    /// A copy without entry `i` (leave-one-out evaluation).
    pub fn without(&self, i: usize) -> Result<SignDatabase> {
        let entries: Vec<_> = self
            .entries
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, e)| e.clone())
            .collect();
        if entries.is_empty() {
            return Err(Error::invalid("i", "the database would be empty"));
        }
        Ok(SignDatabase {
            entries,
            linear: self.linear.clone(),
        })
    }

    /// Classifies grey patches of [`PATCH`]² (from [`candidate_patch`]): for each, the best
    /// entry (largest correlation over the ± [`SHIFT`] px shifts; ties: the first entry) if it
    /// reaches `threshold`. All patches and entries in one submission.
    pub fn classify(
        &self,
        ctx: &Context,
        patches: &[Image<u8>],
        threshold: f64,
    ) -> Result<Vec<Option<Classification>>> {
        let templates: Vec<Template> = self.entries.iter().map(|e| e.1.clone()).collect();
        let mut rec = ctx.recorder();
        let mut pending = Vec::new();
        for p in patches {
            if p.dimensions() != (PATCH, PATCH) {
                return Err(Error::invalid(
                    "patches",
                    format!(
                        "a patch is {}x{}, expected {PATCH}x{PATCH}",
                        p.width(),
                        p.height()
                    ),
                ));
            }
            let d = rec.upload(p)?;
            let maps = rec.match_templates(&d, &templates, Method::CCoeffNormed)?;
            pending.push(
                maps.iter()
                    .map(|m| rec.readback::<i32>(m))
                    .collect::<Result<Vec<_>>>()?,
            );
        }
        rec.submit()?;
        let thr = (threshold * SCORE_ONE as f64).ceil() as i32;
        pending
            .into_iter()
            .map(|rbs| {
                let mut best: Option<(i32, usize)> = None;
                for (i, rb) in rbs.into_iter().enumerate() {
                    let m = rb.wait()?;
                    let s = m.as_slice().iter().copied().max().unwrap_or(i32::MIN);
                    if best.is_none_or(|(b, _)| s > b) {
                        best = Some((s, i));
                    }
                }
                Ok(best
                    .filter(|&(s, _)| s >= thr)
                    .map(|(s, i)| Classification {
                        class_id: self.entries[i].0,
                        confidence: s as f64 / SCORE_ONE as f64,
                        entry: i,
                        by: Classifier::Correlation,
                    }))
            })
            .collect()
    }
}

/// The file of the learned classifier in a database folder.
pub const CLASSIFIER_FILE: &str = "classifier.txt";

/// The grey sign ROIs of a GTSRB-format folder with their class ids (see
/// [`SignDatabase::load`]).
pub fn load_labelled(dir: &Path) -> Result<Vec<(u32, Image<u8>)>> {
    load_rows(dir)?
        .into_iter()
        .map(|r| {
            let g = crate::cpu::color::to_gray(&r.image)?;
            let (x0, y0, x1, y1) = r.roi;
            Ok((
                r.class_id,
                Image::from_fn(x1 - x0, y1 - y0, |x, y| g.get(x0 + x, y0 + y).unwrap())?,
            ))
        })
        .collect()
}

/// A row of a GTSRB-format folder: the whole image, its ROI and class.
#[derive(Debug, Clone)]
pub struct LabelledImage {
    /// The file named by the row, relative to the folder.
    pub file: String,
    /// The image.
    pub image: Image<[u8; 3]>,
    /// The sign's box `(x0, y0, x1, y1)`, exclusive ends.
    pub roi: (u32, u32, u32, u32),
    /// The class id.
    pub class_id: u32,
}

/// Every row of a GTSRB-format folder with its image (see [`SignDatabase::load`]); a missing
/// image or a malformed row is an error naming the line.
pub fn load_rows(dir: &Path) -> Result<Vec<LabelledImage>> {
    load_rows_from(dir, "labels.csv")
}

/// [`load_rows`] of another file of rows in the folder.
pub fn load_rows_from(dir: &Path, file: &str) -> Result<Vec<LabelledImage>> {
    let csv = dir.join(file);
    let text = std::fs::read_to_string(&csv).map_err(|e| {
        Error::Io(format!(
            "{}: {e} (a sign database needs labels.csv)",
            csv.display()
        ))
    })?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(';').collect();
        let bad = |why: &str| Error::Io(format!("{}:{}: {why}", csv.display(), n + 1));
        if f.len() < 8 {
            return Err(bad(
                "expected Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId",
            ));
        }
        let num = |i: usize| f[i].trim().parse::<u32>().map_err(|_| bad("not a number"));
        let (w, h, x1, y1, x2, y2, class) = (
            num(1)?,
            num(2)?,
            num(3)?,
            num(4)?,
            num(5)?,
            num(6)?,
            num(7)?,
        );
        let rgb = Image::<[u8; 3]>::open_rgb(dir.join(f[0]))
            .map_err(|e| bad(&format!("{}: {e}", f[0])))?;
        if rgb.dimensions() != (w, h) {
            return Err(bad(&format!(
                "{} is {}x{}, labels.csv says {w}x{h}",
                f[0],
                rgb.width(),
                rgb.height()
            )));
        }
        if x2 < x1 || y2 < y1 || x2 >= w || y2 >= h {
            return Err(bad("the ROI is not inside the image"));
        }
        out.push(LabelledImage {
            file: f[0].to_string(),
            image: rgb,
            roi: (x1, y1, x2 + 1, y2 + 1),
            class_id: class,
        });
    }
    if out.is_empty() {
        return Err(Error::Io(format!("{}: no entry", csv.display())));
    }
    Ok(out)
}

/// The [`PATCH`]² grey patch a classifier compares: the `w x h` sign box at `(x, y)`
/// enlarged so that the [`ENTRY`]² entries fit inside with ± [`SHIFT`] px to spare, clamped
/// to the image.
pub fn candidate_patch(gray: &Image<u8>, x: u32, y: u32, w: u32, h: u32) -> Result<Image<u8>> {
    let gx = (w as u64 * SHIFT as u64).div_ceil(ENTRY as u64) as u32;
    let gy = (h as u64 * SHIFT as u64).div_ceil(ENTRY as u64) as u32;
    let x0 = x.saturating_sub(gx);
    let y0 = y.saturating_sub(gy);
    let x1 = (x + w + gx).min(gray.width());
    let y1 = (y + h + gy).min(gray.height());
    Ok(equalize(&area_resize(
        gray,
        x0,
        y0,
        x1.saturating_sub(x0),
        y1.saturating_sub(y0),
        PATCH,
    )?))
}

/// Histogram equalisation in integers: each grey level becomes `255 * (pixels at or below
/// it) / pixels`, rounded down — the "normalised" patch of the classifier, robust to the
/// lighting of the scene.
pub fn equalize(img: &Image<u8>) -> Image<u8> {
    let mut hist = [0u64; 256];
    for &v in img.as_slice() {
        hist[v as usize] += 1;
    }
    let n = img.as_slice().len().max(1) as u64;
    let mut lut = [0u8; 256];
    let mut acc = 0u64;
    for (v, h) in hist.iter().enumerate() {
        acc += h;
        lut[v] = (255 * acc / n) as u8;
    }
    Image::from_vec(
        img.width(),
        img.height(),
        img.as_slice().iter().map(|&v| lut[v as usize]).collect(),
    )
    .expect("same size")
}

/// A region of the half-resolution red map where a sign may lie (see [`SignDetector`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// `(x0, y0, x1, y1)` on the half-resolution map, px, exclusive ends.
    pub bbox: (u32, u32, u32, u32),
    /// The red component's side (the larger of its box's sides), half-resolution px.
    pub side: u32,
}

/// Model sides on the frame above this (px) are correlated on the quarter-resolution red
/// map, the rest on the half-resolution one.
pub const QUARTER_FROM: u32 = 40;

/// A drawn model.
#[derive(Debug, Clone)]
struct ModelEntry {
    shape: Shape,
    /// 1: the half-resolution map, 2: the quarter-resolution one.
    level: u32,
    /// The side on its map, px.
    side: u32,
    template: Template,
}

impl ModelEntry {
    /// The side on the half-resolution map, px.
    fn half_side(&self) -> u32 {
        self.side << (self.level - 1)
    }
}

/// The traffic-sign detector (see the module docs). Models are drawn once.
pub struct SignDetector {
    params: SignParams,
    /// Triangles first, large to small.
    models: Vec<ModelEntry>,
    /// The circles of the achromatic path, all on the half-resolution map: (side, model).
    half_circles: Vec<(u32, Template)>,
}

impl SignDetector {
    /// Draws the models.
    pub fn new(params: SignParams) -> Result<SignDetector> {
        params.check()?;
        let mut models = Vec::new();
        let mut sizes = params.sizes.clone();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        sizes.dedup();
        for &shape in params.shapes() {
            for &s in &sizes {
                let level = if s > QUARTER_FROM { 2 } else { 1 };
                let side = s >> level;
                let m = model(shape, side, params.border, params.sigma);
                models.push(ModelEntry {
                    shape,
                    level,
                    side,
                    template: Template::new(&m, None)?,
                });
            }
        }
        let half_circles = models
            .iter()
            .filter(|m| m.shape == Shape::Circle)
            .map(|m| {
                let s = m.half_side();
                let t = model(Shape::Circle, s, params.border, params.sigma);
                Ok((s, Template::new(&t, None)?))
            })
            .collect::<Result<_>>()?;
        Ok(SignDetector {
            params,
            models,
            half_circles,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SignParams {
        &self.params
    }

    /// The regions worth a correlation: the 8-connected components of the dilated gate
    /// mask (half-resolution red map at least [`SignParams::gate`]), each enlarged by half
    /// its side (4..=24 px) and clamped to the map; regions over [`REGION_TILE`] px are
    /// cut into overlapping tiles. The [`SignParams::max_regions`] with the largest red
    /// components are kept.
    pub fn regions(&self, gate: &Image<u8>) -> Vec<Region> {
        let (w, h) = gate.dimensions();
        let (_, blobs) = baseline::blobs(gate);
        let smallest = self.models.iter().map(|m| m.half_side()).min().unwrap_or(1);
        let mut blobs: Vec<_> = blobs
            .into_iter()
            .filter(|b| (b.bbox.2 - b.bbox.0).max(b.bbox.3 - b.bbox.1) + 2 >= smallest / 2)
            .collect();
        blobs.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
        let mut out = Vec::new();
        for b in blobs.iter().take(self.params.max_regions) {
            let side = (b.bbox.2 - b.bbox.0).max(b.bbox.3 - b.bbox.1);
            let pad = (side / 2).clamp(4, 24);
            let x0 = b.bbox.0.saturating_sub(pad);
            let y0 = b.bbox.1.saturating_sub(pad);
            let x1 = (b.bbox.2 + pad).min(w);
            let y1 = (b.bbox.3 + pad).min(h);
            let tiles = |a: u32, b: u32| -> Vec<(u32, u32)> {
                if b - a <= REGION_TILE {
                    return vec![(a, b)];
                }
                let step = REGION_TILE / 2;
                let mut v = Vec::new();
                let mut t = a;
                loop {
                    let e = (t + REGION_TILE).min(b);
                    v.push((e.saturating_sub(REGION_TILE).max(a), e));
                    if e == b {
                        break;
                    }
                    t += step;
                }
                v
            };
            let tiled = x1 - x0 > REGION_TILE || y1 - y0 > REGION_TILE;
            for &(ty0, ty1) in &tiles(y0, y1) {
                for &(tx0, tx1) in &tiles(x0, x1) {
                    // A tile of a large component is kept where the gate holds at least the
                    // ring of the smallest model.
                    let lit: usize = (ty0..ty1)
                        .map(|y| {
                            gate.row(y)[tx0 as usize..tx1 as usize]
                                .iter()
                                .filter(|&&v| v > 0)
                                .count()
                        })
                        .sum();
                    if tiled && lit < 3 * smallest as usize {
                        continue;
                    }
                    out.push(Region {
                        bbox: (tx0, ty0, tx1, ty1),
                        side,
                    });
                }
            }
        }
        out
    }

    /// Every candidate before the suppression (each region's best peaks of each model at
    /// least [`SignParams::detect_threshold`]), with the regions and the grey frame.
    pub fn candidates(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
    ) -> Result<(Vec<Detection>, Vec<Region>, Image<u8>)> {
        crate::image::ensure_not_empty("frame", frame)?;
        let (w, h) = frame.dimensions();
        let smallest = self.models.iter().map(|m| m.half_side()).min().unwrap_or(1);
        if w / 2 < smallest || h / 2 < smallest {
            return Err(Error::invalid(
                "frame",
                format!("a {w}x{h} frame is smaller than every model"),
            ));
        }
        // Submission 1: the red map at half resolution, its gate mask, the grey frame.
        let mut rec = ctx.recorder();
        let f = rec.upload(frame)?;
        let balanced = if self.params.white_balance {
            Some(grey_world(frame)?)
        } else {
            None
        };
        let fb = match &balanced {
            Some(b) => rec.upload(b)?,
            None => f.clone(),
        };
        let red = match self.params.space {
            RedSpace::Hsi => rec.red_enhance(&fb, self.params.red)?,
            RedSpace::NormalisedRgb => rec.upload(&red_normalised_rgb(
                balanced.as_ref().unwrap_or(frame),
                self.params.red.sat_min,
            )?)?,
        };
        let red1 = rec.pyr_down(&red)?;
        let red2 = rec.pyr_down(&red1)?;
        let gate = rec.in_range_gray(&red1, self.params.gate, 255)?;
        let gate = rec.dilate(
            &gate,
            crate::cpu::morphology::StructuringElement::rect(3, 3),
            1,
        )?;
        let gray = rec.to_gray(&f)?;
        let (red_rb, red2_rb, gate_rb, gray_rb) = (
            rec.readback::<u8>(&red1)?,
            rec.readback::<u8>(&red2)?,
            rec.readback::<u8>(&gate)?,
            rec.readback::<u8>(&gray)?,
        );
        rec.submit()?;
        let (red1, red2, gate) = (red_rb.wait()?, red2_rb.wait()?, gate_rb.wait()?);
        let regions = self.regions(&gate);
        // Submission 2: every fitting model on every region of its map.
        let mut work = Vec::new();
        for r in &regions {
            for (level, map) in [(1u32, &red1), (2, &red2)] {
                let sh = level - 1;
                let x0 = r.bbox.0 >> sh;
                let y0 = r.bbox.1 >> sh;
                let x1 = r.bbox.2.div_ceil(1 << sh).min(map.width());
                let y1 = r.bbox.3.div_ceil(1 << sh).min(map.height());
                let (rw, rh) = (x1 - x0, y1 - y0);
                let fits: Vec<&ModelEntry> = self
                    .models
                    .iter()
                    // A component of one sign is no more than about four times the model (a
                    // ring with speckle around it); larger ones are clutter merged with
                    // anything.
                    .filter(|m| {
                        m.level == level
                            && m.side <= rw
                            && m.side <= rh
                            && (r.side > REGION_TILE || 4 * m.half_side() + 8 >= r.side)
                    })
                    .collect();
                if fits.is_empty() {
                    continue;
                }
                let crop = Image::from_fn(rw, rh, |x, y| map.get(x0 + x, y0 + y).unwrap())?;
                work.push(((x0, y0, level), crop, fits));
            }
        }
        let thr = (self.params.detect_threshold * SCORE_ONE as f64).ceil() as i32;
        let peaks = |(x0, y0, level): (u32, u32, u32), m: &ModelEntry, map: &Image<i32>| {
            // A peak for each place a sign of this size could take, at least 4.
            let s = m.side;
            let places = ((map.width() + s - 1) * (map.height() + s - 1) / (s * s)).clamp(4, 64);
            find_peaks(map, Method::CCoeffNormed, thr, s / 2, places as usize)
                .into_iter()
                .map(|p| Detection {
                    x: (x0 + p.x) << level,
                    y: (y0 + p.y) << level,
                    size: s << level,
                    shape: m.shape,
                    channel: Channel::Red,
                    score: p.score as f64 / SCORE_ONE as f64,
                    class: None,
                })
                .collect::<Vec<_>>()
        };
        let mut cands = Vec::new();
        if ctx.is_gpu() {
            let mut rec = ctx.recorder();
            let mut jobs = Vec::new();
            for (meta, crop, fits) in &work {
                let d = rec.upload(crop)?;
                let ts: Vec<Template> = fits.iter().map(|m| m.template.clone()).collect();
                let maps = rec.match_templates(&d, &ts, Method::CCoeffNormed)?;
                for (m, sm) in fits.iter().zip(maps) {
                    jobs.push((*meta, *m, rec.readback::<i32>(&sm)?));
                }
            }
            rec.submit()?;
            for (meta, m, rb) in jobs {
                cands.extend(peaks(meta, m, &rb.wait()?));
            }
        } else {
            // The CPU reference: the same sums (`match_templates` is what its recorder runs), the
            // regions shared out over the context's threads, so the result does not depend on
            // the thread count. Only scores of at least the threshold make peaks, so the maps
            // need only those exact (`match_templates_above`: the same peaks).
            let one = |(meta, crop, fits): &((u32, u32, u32), Image<u8>, Vec<&ModelEntry>)| -> Result<Vec<Detection>> {
                let ts: Vec<Template> = fits.iter().map(|m| m.template.clone()).collect();
                let maps = crate::cpu::correlation::match_templates_above(
                    crop,
                    &ts,
                    Method::CCoeffNormed,
                    thr,
                )?;
                Ok(fits.iter().zip(&maps).flat_map(|(m, map)| peaks(*meta, m, map)).collect())
            };
            // Regions on the context's threads (rayon balances their very different sizes);
            // results are collected in order.
            let all: Vec<Vec<Detection>> = ctx.install(|| {
                crate::cpu::par::map_items(&work, 1, one)
                    .into_iter()
                    .collect::<Result<_>>()
            })?;
            cands.extend(all.into_iter().flatten());
        }
        Ok((cands, regions, gray_rb.wait()?))
    }

    /// The candidates the classifier sees: the best places of each shape (boxes of one
    /// shape overlapping more than [`PROPOSAL_IOU`] are one, at most [`MAX_CANDIDATES`] a
    /// shape), with the grey frame.
    pub fn proposals(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
    ) -> Result<(Vec<Detection>, Image<u8>)> {
        self.proposals_at(ctx, frame, PROPOSAL_IOU)
    }

    /// [`SignDetector::proposals`] with boxes of one shape overlapping more than `same_iou`
    /// taken as one place (`vv signs db` mines at [`MINING_IOU`]).
    pub fn proposals_at(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
        same_iou: f64,
    ) -> Result<(Vec<Detection>, Image<u8>)> {
        if !(0.0..=1.0).contains(&same_iou) {
            return Err(Error::invalid(
                "same_iou",
                format!("an IoU in 0..=1, got {same_iou}"),
            ));
        }
        let (cands, _, g) = self.candidates(ctx, frame)?;
        let mut per_shape = Vec::new();
        for &shape in self.params.shapes() {
            let c: Vec<Detection> = cands.iter().filter(|d| d.shape == shape).cloned().collect();
            // Only near-duplicates go: the classifier picks among overlapping sizes.
            per_shape.extend(suppress_where(
                c,
                MAX_CANDIDATES,
                |d| d.score,
                |a, b| iou(a.bbox(), b.bbox()) > same_iou,
            ));
        }
        if self.params.achromatic {
            per_shape.extend(self.achromatic(ctx, frame, &[])?);
        }
        Ok((per_shape, g))
    }

    /// Streams RGB `frames` (any iterator; see [`crate::stream`]): [`SignDetector::detect`]
    /// of each frame, in order, in bounded batches.
    pub fn stream<'s>(
        &'s self,
        ctx: &'s Context,
        frames: impl IntoIterator<Item = Result<Image<[u8; 3]>>> + 's,
        db: Option<&'s SignDatabase>,
        opts: crate::stream::StreamOptions,
    ) -> crate::stream::FrameStream<'s, [u8; 3], Vec<Result<Vec<Detection>>>, Vec<Detection>> {
        let mut frames = frames.into_iter().peekable();
        let px = frames
            .peek()
            .and_then(|f| f.as_ref().ok())
            .map_or(0, |f| f.width() as usize * f.height() as usize * 3);
        match crate::stream::batch_of(ctx, opts, px) {
            Ok(batch) => crate::stream::FrameStream::new(
                frames,
                batch,
                move |f: &[&Image<[u8; 3]>]| {
                    Ok(f.iter().map(|f| self.detect(ctx, f, db)).collect())
                },
                Ok,
            ),
            Err(e) => crate::stream::FrameStream::failed(e),
        }
    }

    /// Detects signs in an RGB frame, and classifies them when `db` is given.
    ///
    /// Without a database the candidates compete across shapes by correlation ([`suppress`]).
    /// With one, the classifier verifies and decides the class: the [`proposals`] of each
    /// shape are classified, a candidate is dropped when no class is accepted, and the rest
    /// compete for their place: first those whose class's sign has their model's shape
    /// ([`class_shapes`]), by the classifier's confidence, then the others by confidence
    /// (learned classifier only, at [`SignParams::other_shape_probability`]; the paper's
    /// correlation classifier needs the shapes to agree). A detection keeps its model's
    /// shape and box.
    ///
    /// [`proposals`]: SignDetector::proposals
    pub fn detect(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
        db: Option<&SignDatabase>,
    ) -> Result<Vec<Detection>> {
        let p = &self.params;
        let Some(db) = db else {
            let (cands, _, _) = self.candidates(ctx, frame)?;
            let mut found = suppress(cands, p.max_signs, p.size_bonus);
            if p.achromatic {
                found.extend(self.achromatic(ctx, frame, &found)?);
            }
            return Ok(found);
        };
        let (mut props, g) = self.proposals(ctx, frame)?;
        classify_detections(ctx, frame, &g, db, p, &mut props)?;
        Ok(settle(props, p))
    }

    /// End-of-prohibition signs: circles on the whole half-resolution achromatic mask
    /// (grey is everywhere, so no red gate applies), away from the red finds.
    fn achromatic(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
        taken: &[Detection],
    ) -> Result<Vec<Detection>> {
        let mut rec = ctx.recorder();
        let f = rec.upload(frame)?;
        let a = rec.achromatic_mask(&f, self.params.achromatic_threshold)?;
        let a1 = rec.pyr_down(&a)?;
        let (w, h) = a1.dimensions();
        let circles: Vec<&(u32, Template)> = self
            .half_circles
            .iter()
            .filter(|m| m.0 <= w && m.0 <= h)
            .collect();
        let ts: Vec<Template> = circles.iter().map(|m| m.1.clone()).collect();
        let maps = rec.match_templates(&a1, &ts, Method::CCoeffNormed)?;
        let rbs = maps
            .iter()
            .map(|m| rec.readback::<i32>(m))
            .collect::<Result<Vec<_>>>()?;
        rec.submit()?;
        let thr = (self.params.detect_threshold * SCORE_ONE as f64).ceil() as i32;
        let mut cands = Vec::new();
        for (m, rb) in circles.iter().zip(rbs) {
            let map = rb.wait()?;
            for p in find_peaks(
                &map,
                Method::CCoeffNormed,
                thr,
                m.0 / 2,
                self.params.max_signs,
            ) {
                let d = Detection {
                    x: 2 * p.x,
                    y: 2 * p.y,
                    size: 2 * m.0,
                    shape: Shape::Circle,
                    channel: Channel::Achromatic,
                    score: p.score as f64 / SCORE_ONE as f64,
                    class: None,
                };
                if !taken.iter().any(|t| overlaps(t, &d)) {
                    cands.push(d);
                }
            }
        }
        Ok(suppress(
            cands,
            self.params.max_signs,
            self.params.size_bonus,
        ))
    }
}

/// The normalised-RGB red enhancement of the ablation: `255 (R - max(G, B)) / (R + G + B)`
/// (integer division) where that is at least `min`, else 0.
pub fn red_normalised_rgb(frame: &Image<[u8; 3]>, min: u8) -> Result<Image<u8>> {
    map_pixels(frame, |p| {
        let (r, g, b) = (p[0] as u32, p[1] as u32, p[2] as u32);
        let d = r.saturating_sub(g.max(b));
        let v = (255 * d).checked_div(r + g + b).unwrap_or(0);
        if v >= min as u32 {
            v as u8
        } else {
            0
        }
    })
}

/// `f` of every pixel of a non-empty frame (an error naming `frame` when it is empty).
pub(crate) fn map_pixels<T: crate::Pixel>(
    frame: &Image<[u8; 3]>,
    f: impl Fn([u8; 3]) -> T,
) -> Result<Image<T>> {
    crate::image::ensure_not_empty("frame", frame)?;
    Image::from_vec(
        frame.width(),
        frame.height(),
        frame.as_slice().iter().map(|&p| f(p)).collect(),
    )
}

/// Grey-world white balance: each channel scaled by `mean grey / mean of the channel` (the
/// means over the whole frame; gains in Q8, within 0.5..=2), through one 256-entry table a
/// channel, rounded and saturated. Integers only: the same on every backend.
pub fn grey_world(frame: &Image<[u8; 3]>) -> Result<Image<[u8; 3]>> {
    crate::image::ensure_not_empty("frame", frame)?;
    let mut sum = [0u64; 3];
    for p in frame.as_slice() {
        for c in 0..3 {
            sum[c] += p[c] as u64;
        }
    }
    let total = sum[0] + sum[1] + sum[2];
    let mut lut = [[0u8; 256]; 3];
    for c in 0..3 {
        // gain = (total / 3) / sum[c], in Q8.
        let gain = if sum[c] == 0 {
            256
        } else {
            ((total * 256 + 3 * sum[c] / 2) / (3 * sum[c])).clamp(128, 512)
        };
        for v in 0..256u64 {
            lut[c][v as usize] = ((v * gain + 128) >> 8).min(255) as u8;
        }
    }
    map_pixels(frame, |p| {
        [
            lut[0][p[0] as usize],
            lut[1][p[1] as usize],
            lut[2][p[2] as usize],
        ]
    })
}

/// The largest side of a region the correlation runs on, half-resolution px: larger
/// regions are cut into tiles of this side overlapping by half.
pub const REGION_TILE: u32 = 128;

/// True when two detections claim one place: IoU above 0.3, or the centre of either inside
/// the other's box.
fn overlaps(a: &Detection, b: &Detection) -> bool {
    let (ka, kb) = (a.bbox(), b.bbox());
    let inside = |k: (u32, u32, u32, u32), d: &Detection| {
        let (cx, cy) = (d.x + d.size / 2, d.y + d.size / 2);
        (k.0..k.2).contains(&cx) && (k.1..k.3).contains(&cy)
    };
    iou(ka, kb) > 0.3 || inside(ka, b) || inside(kb, a)
}

/// Non-maximum suppression across shapes and sizes: candidates ranked by `score +
/// size_bonus * log2(size)` (a part of a large sign matches a small model well — a
/// triangle's corner, an arc of a ring — so the larger model gets a bonus, as the paper
/// takes large models first); see [`suppress_by`].
pub fn suppress(cands: Vec<Detection>, max: usize, size_bonus: f64) -> Vec<Detection> {
    suppress_by(cands, max, |d| {
        d.score + size_bonus * (d.size as f64).log2()
    })
}

/// The most candidates of one shape a frame that go on to the classifier.
///
/// More proposals reach signs that red clutter outranks by correlation, and give the
/// classifier more chances of a false detection; the hard non-signs of `vv signs db`
/// ([`eval::mine_hard_negatives`], mined at this cap) pay for the second. On the design
/// half's two folds (a database built on each, run on the other; 202 red signs, 150
/// frames), sign probability 0.6: 64 without hard non-signs (before) found 163 at 0.240
/// false detections a frame; with them, 64 found 161 at 0.187, 128 found 167 at 0.233 (and
/// 166 at 0.193 at probability 0.7), 256 found 169 at 0.233 (probability 0.7) for a fifth
/// more frame time, and 1000 found 168 at 0.233 (probability 0.8) for three times the
/// frame time. Without hard
/// non-signs, 128 found 166 at 0.407 and 1000 found 172 at 0.740.
pub const MAX_CANDIDATES: usize = 128;

/// The shape of a GTSRB class's sign: danger signs are triangles pointing up, yield (13)
/// points down, the other ids up to 42 are round (stop, 14, is an octagon, matched by the
/// circle); `None` for ids GTSRB does not have.
pub fn class_shape(class_id: u32) -> Option<Shape> {
    class_shapes(class_id).first().copied()
}

/// Every shape whose proposals may hold a sign of `class_id` (GTSRB ids; empty for
/// others): the filled red ones (stop 14, no entry 17) are found by the ring and by the
/// disc.
pub fn class_shapes(class_id: u32) -> &'static [Shape] {
    match class_id {
        11 | 18..=31 => &[Shape::TriangleUp],
        13 => &[Shape::TriangleDown],
        14 | 17 => &[Shape::Circle, Shape::Disc],
        0..=42 => &[Shape::Circle],
        _ => &[],
    }
}

/// The classified proposals that become detections (see [`SignDetector::detect`]): those
/// with a class, a class of another shape than the model only by the learned classifier at
/// [`SignParams::other_shape_probability`]; shape-agreeing ones take their places first (by
/// confidence), then the others where no place is taken, at most [`SignParams::max_signs`].
fn settle(mut props: Vec<Detection>, p: &SignParams) -> Vec<Detection> {
    let agrees = |d: &Detection| {
        d.class.as_ref().is_some_and(|c| {
            let s = class_shapes(c.class_id);
            s.is_empty() || s.contains(&d.shape)
        })
    };
    props.retain(|d| {
        d.class.as_ref().is_some_and(|c| {
            agrees(d)
                || (c.by == Classifier::Linear
                    && p.other_shape_probability.is_some_and(|t| c.confidence >= t))
        })
    });
    // Confidences are at most 1, so agreeing proposals rank above every other one.
    suppress_by(props, p.max_signs, |d| {
        d.class.as_ref().map_or(0.0, |c| c.confidence) + if agrees(d) { 1.0 } else { 0.0 }
    })
}

/// Two proposals of one shape with boxes overlapping more than this (IoU) are one. Two
/// neighbouring model sizes (about 1.2 apart) at one centre overlap at IoU 0.69, so at 0.75
/// both go on to the classifier, which picks; at 0.5 the smaller model, often the better
/// correlated (a ring's inner edge), took the sign's place. On the two folds of GTSDB's
/// design half (see [`SignParams::other_shape_probability`]; other-shape probability 0.9)
/// 0.5 found 158 of 202 red signs at 0.25 false detections a frame, 0.65 160 at 0.25, 0.75
/// 165 at 0.27 (163 at 0.24 with other-shape probability 0.95), 0.85 the same as 0.75, and
/// 1 (exact duplicates only; the [`MAX_CANDIDATES`] of a shape then fill with
/// near-duplicates) 160 at 0.19.
/// The classifier of those runs was trained on proposals mined at [`MINING_IOU`].
pub const PROPOSAL_IOU: f64 = 0.75;

/// [`PROPOSAL_IOU`] of the proposals `vv signs db` mines (distinct places). Mined at 0.75
/// too, the 60 non-signs a frame fill with neighbouring sizes of the same few places, and
/// the two design folds' false detections rose from 0.24 to 0.47 a frame.
pub const MINING_IOU: f64 = 0.5;

/// Non-maximum suppression by `key` (larger first; ties: the earlier candidate): each
/// candidate kept unless it claims the place of one kept before (IoU above 0.3, or the
/// centre of either inside the other's box); at most `max` kept, returned in the order
/// kept.
pub fn suppress_by(
    cands: Vec<Detection>,
    max: usize,
    key: impl Fn(&Detection) -> f64,
) -> Vec<Detection> {
    suppress_where(cands, max, key, overlaps)
}

/// [`suppress_by`] with the rule `same(kept, candidate)` for one place.
pub fn suppress_where(
    mut cands: Vec<Detection>,
    max: usize,
    key: impl Fn(&Detection) -> f64,
    same: impl Fn(&Detection, &Detection) -> bool,
) -> Vec<Detection> {
    let key: Vec<f64> = cands.iter().map(&key).collect();
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| key[b].total_cmp(&key[a]).then(a.cmp(&b)));
    let mut keep: Vec<usize> = Vec::new();
    for i in order {
        if keep.len() >= max {
            break;
        }
        if !keep.iter().any(|&k| same(&cands[k], &cands[i])) {
            keep.push(i);
        }
    }
    let mut slots: Vec<Option<Detection>> = cands.drain(..).map(Some).collect();
    keep.into_iter().filter_map(|i| slots[i].take()).collect()
}

/// Classifies detections in place with [`SignDatabase::classifier`]: `class` is `None`
/// where the confidence is below its threshold in `params`. The correlation classifier:
/// the best entry's correlation against [`SignParams::class_threshold`], in one submission
/// on the grey frame. The learned one, on the host on the RGB frame: the probability that
/// it is a sign at all (`1 - P(BACKGROUND)`) against [`SignParams::sign_probability`], its
/// class from the pictogram stage when the classifier has one (see [`linear`]).
pub fn classify_detections(
    ctx: &Context,
    frame: &Image<[u8; 3]>,
    gray: &Image<u8>,
    db: &SignDatabase,
    params: &SignParams,
    found: &mut [Detection],
) -> Result<()> {
    if found.is_empty() {
        return Ok(());
    }
    if let Some(lc) = db.linear() {
        // Each verdict reads only its own box: shared out over the threads, the same for any
        // number of them.
        let boxes: &[Detection] = found;
        let verdicts = ctx.install(|| {
            crate::cpu::par::map_items(boxes, 4, |d| {
                lc.classify_box(frame, d.bbox(), params.sign_probability)
            })
        });
        for (d, v) in found.iter_mut().zip(verdicts) {
            d.class = v?.map(|(class_id, p)| Classification {
                class_id,
                confidence: p,
                entry: lc
                    .pictogram
                    .as_deref()
                    .unwrap_or(lc)
                    .classes
                    .binary_search(&class_id)
                    .unwrap_or(0),
                by: Classifier::Linear,
            });
        }
        return Ok(());
    }
    let patches = found
        .iter()
        .map(|d| {
            let (x0, y0, x1, y1) = d.bbox();
            let (x1, y1) = (x1.min(gray.width()), y1.min(gray.height()));
            candidate_patch(gray, x0, y0, x1 - x0, y1 - y0)
        })
        .collect::<Result<Vec<_>>>()?;
    let classes = db.classify(ctx, &patches, params.class_threshold)?;
    for (d, c) in found.iter_mut().zip(classes) {
        d.class = c;
    }
    Ok(())
}

/// What a GTSRB class means to the speed supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignKind {
    /// A speed limit, km/h.
    SpeedLimit(u32),
    /// The end of every limit (GTSRB 32) or of one (GTSRB 6: end of 80).
    EndOfLimit,
    /// A warning sign (red triangle).
    Warning,
    /// Anything else.
    Other,
}

/// The kind of a GTSRB class id.
pub fn gtsrb_kind(class_id: u32) -> SignKind {
    match class_id {
        0 => SignKind::SpeedLimit(20),
        1 => SignKind::SpeedLimit(30),
        2 => SignKind::SpeedLimit(50),
        3 => SignKind::SpeedLimit(60),
        4 => SignKind::SpeedLimit(70),
        5 => SignKind::SpeedLimit(80),
        7 => SignKind::SpeedLimit(100),
        8 => SignKind::SpeedLimit(120),
        6 | 32 => SignKind::EndOfLimit,
        11 | 18..=31 => SignKind::Warning,
        _ => SignKind::Other,
    }
}

/// An alert of the [`SpeedSupervisor`].
#[derive(Debug, Clone, PartialEq)]
pub enum Alert {
    /// The speed exceeds the limit in force.
    OverLimit {
        /// The limit, km/h.
        limit_kmh: u32,
        /// The vehicle's speed, km/h.
        speed_kmh: f64,
    },
    /// A warning sign was recognised while driving faster than the warning speed.
    WarningAtSpeed {
        /// Its class id.
        class_id: u32,
        /// The vehicle's speed, km/h.
        speed_kmh: f64,
    },
}

/// The seed's warning logic: keeps the last speed limit recognised and checks the speed.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedSupervisor {
    /// Warning signs alert above this speed, km/h.
    pub warning_speed_kmh: f64,
    /// The limit in force, km/h (none before the first limit sign or after an end sign).
    pub limit_kmh: Option<u32>,
}

impl SpeedSupervisor {
    /// A supervisor alerting on warning signs above `warning_speed_kmh`.
    pub fn new(warning_speed_kmh: f64) -> Result<SpeedSupervisor> {
        if !(warning_speed_kmh.is_finite() && warning_speed_kmh >= 0.0) {
            return Err(Error::invalid(
                "warning_speed_kmh",
                format!("must be finite and non-negative, got {warning_speed_kmh}"),
            ));
        }
        Ok(SpeedSupervisor {
            warning_speed_kmh,
            limit_kmh: None,
        })
    }

    /// Updates the limit from the recognised class ids of one frame and checks `speed_kmh`.
    pub fn update(&mut self, class_ids: &[u32], speed_kmh: f64) -> Result<Vec<Alert>> {
        if !(speed_kmh.is_finite() && speed_kmh >= 0.0) {
            return Err(Error::invalid(
                "speed_kmh",
                format!("must be finite and non-negative, got {speed_kmh}"),
            ));
        }
        let mut alerts = Vec::new();
        for &c in class_ids {
            match gtsrb_kind(c) {
                SignKind::SpeedLimit(l) => self.limit_kmh = Some(l),
                SignKind::EndOfLimit => self.limit_kmh = None,
                SignKind::Warning if speed_kmh > self.warning_speed_kmh => {
                    alerts.push(Alert::WarningAtSpeed {
                        class_id: c,
                        speed_kmh,
                    })
                }
                _ => {}
            }
        }
        if let Some(l) = self.limit_kmh {
            if speed_kmh > l as f64 {
                alerts.push(Alert::OverLimit {
                    limit_kmh: l,
                    speed_kmh,
                });
            }
        }
        Ok(alerts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn classified(
        x: u32,
        shape: Shape,
        class_id: u32,
        confidence: f64,
        by: Classifier,
    ) -> Detection {
        Detection {
            x,
            y: 0,
            size: 20,
            shape,
            channel: Channel::Red,
            score: 0.5,
            class: Some(Classification {
                class_id,
                confidence,
                entry: 0,
                by,
            }),
        }
    }

    #[test]
    fn a_proposal_of_another_shape_is_kept_only_where_no_agreeing_one_is() {
        use Classifier::*;
        let p = SignParams::default();
        let t = p.other_shape_probability.unwrap();
        // Place 0: a ring classified as a limit (agrees) and a more confident triangle over
        // it taken for the same limit; place 100: only a triangle taken for a limit.
        let props = vec![
            classified(0, Shape::Circle, 3, 0.7, Linear),
            classified(2, Shape::TriangleUp, 3, 0.99, Linear),
            classified(100, Shape::TriangleUp, 3, 0.99, Linear),
        ];
        let got: Vec<(u32, Shape)> = settle(props, &p).iter().map(|d| (d.x, d.shape)).collect();
        assert_eq!(got, vec![(0, Shape::Circle), (100, Shape::TriangleUp)]);
        // Under the threshold, by the correlation classifier, or with `None`: dropped.
        let lone = |c, by| vec![classified(100, Shape::TriangleUp, 3, c, by)];
        assert!(settle(lone(t - 0.01, Linear), &p).is_empty());
        assert_eq!(settle(lone(t, Linear), &p).len(), 1);
        assert!(settle(lone(0.99, Correlation), &p).is_empty());
        let strict = SignParams {
            other_shape_probability: None,
            ..SignParams::default()
        };
        assert!(settle(lone(0.99, Linear), &strict).is_empty());
        // An unclassified proposal never becomes a detection.
        let mut none = classified(0, Shape::Circle, 3, 0.9, Linear);
        none.class = None;
        assert!(settle(vec![none], &p).is_empty());
    }
}
