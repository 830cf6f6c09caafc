//! IVVI's traffic-sign detector and classifier (seed 002, Section 6) on the correlation
//! family.
//!
//! **Detection.** Models of the sign borders — circles, triangles point up, triangles point
//! down (yield) — at a range of sizes, drawn on the host with a Gaussian cross-section at the
//! border (the seed found fuzzy borders better than sharp ones), are correlated
//! (`TM_CCOEFF_NORMED`, all models in one submission) with the red-enhanced image (warning and
//! prohibition signs: red borders) and, for circles, with the achromatic mask
//! (end-of-prohibition signs: no red). Triangles are taken first, then circles, from the largest
//! size to the smallest; a place already claimed by a larger or earlier model is skipped (a
//! circle fits inside a triangle).
//!
//! **Classification.** The detected region is converted to grey, reduced by integer area
//! averaging to [`PATCH`]² (the box enlarged by a margin, so that the database entry can
//! shift by ± [`SHIFT`] px), and correlated with every database entry ([`ENTRY`]² grey
//! patches, the same normalisation) in one submission; the best entry gives the class and
//! its score the confidence; below the threshold the sign is rejected.
//!
//! **Speed supervisor.** Given the recognised signs and the vehicle's speed, it reports a
//! speed over the last limit seen and a warning sign passed while above a threshold speed.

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
    /// Model sides, px (each at least 12 and at most 181).
    pub sizes: Vec<u32>,
    /// Border thickness as a fraction of the side.
    pub border: f64,
    /// Gaussian sigma of the border's fuzzy edges as a fraction of the side.
    pub sigma: f64,
    /// Least normalised correlation of a detection, in (0, 1].
    pub detect_threshold: f64,
    /// Least correlation of a classification, in (0, 1]; below it the sign is rejected.
    pub class_threshold: f64,
    /// The red enhancement.
    pub red: RedParams,
    /// Correlate circles with the achromatic mask too (end-of-prohibition signs).
    pub achromatic: bool,
    /// The achromatic mask's threshold, grey levels.
    pub achromatic_threshold: u32,
    /// Most detections kept.
    pub max_signs: usize,
}

impl Default for SignParams {
    fn default() -> Self {
        SignParams {
            sizes: vec![20, 24, 28, 33, 39, 46, 54, 64, 76],
            border: 0.14,
            sigma: 0.035,
            detect_threshold: 0.5,
            class_threshold: 0.35,
            red: RedParams {
                hue_window: 6,
                sat_min: 25,
            },
            achromatic: false,
            achromatic_threshold: 30,
            max_signs: 16,
        }
    }
}

impl SignParams {
    fn check(&self) -> Result<()> {
        if self.sizes.is_empty() || self.sizes.iter().any(|&s| !(12..=181).contains(&s)) {
            return Err(Error::invalid(
                "sizes",
                "give model sides within 12..=181 px",
            ));
        }
        for (arg, v, lo, hi) in [
            ("border", self.border, 0.01, 0.5),
            ("sigma", self.sigma, 0.0, 0.5),
            ("detect_threshold", self.detect_threshold, 1e-6, 1.0),
            ("class_threshold", self.class_threshold, 1e-6, 1.0),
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
        Shape::Circle => ((x - c).powi(2) + (y - c).powi(2)).sqrt() - 0.48 * s,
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
/// off as a Gaussian of `sigma * s` outside it, 0 far away. Host code, computed once.
pub fn model(shape: Shape, s: u32, border: f64, sigma: f64) -> Image<u8> {
    let sf = s as f64;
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
    /// The box as `(x0, y0, x1, y1)`, px (x1, y1 exclusive).
    pub fn bbox(&self) -> (u32, u32, u32, u32) {
        (self.x, self.y, self.x + self.size, self.y + self.size)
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

/// A classification result.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// The class id (GTSRB numbering for the test database).
    pub class_id: u32,
    /// The best entry's normalised correlation, in [-1, 1].
    pub confidence: f64,
    /// The index of the best entry in the database.
    pub entry: usize,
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
        Ok(SignDatabase { entries })
    }

    /// Loads a folder in GTSRB's ground-truth format: `labels.csv` (semicolon-separated,
    /// `Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId[;...]`, a header line) and
    /// the images it names; each entry is the sign's ROI (inclusive corners) in grey.
    pub fn load(dir: impl AsRef<Path>) -> Result<SignDatabase> {
        SignDatabase::from_images(&load_labelled(dir.as_ref())?)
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
        Ok(SignDatabase { entries })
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
                    }))
            })
            .collect()
    }
}

/// The grey sign ROIs of a GTSRB-format folder with their class ids (see
/// [`SignDatabase::load`]).
pub fn load_labelled(dir: &Path) -> Result<Vec<(u32, Image<u8>)>> {
    let csv = dir.join("labels.csv");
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
        let rgb = Image::<[u8; 3]>::open_rgb(dir.join(f[0]))?;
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
        let g = crate::cpu::color::to_gray(&rgb)?;
        let roi = Image::from_fn(x2 - x1 + 1, y2 - y1 + 1, |x, y| {
            g.get(x1 + x, y1 + y).unwrap()
        })?;
        out.push((class, roi));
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

/// The traffic-sign detector (see the module docs). Models are drawn once.
pub struct SignDetector {
    params: SignParams,
    models: Vec<(Shape, u32, Template)>,
}

impl SignDetector {
    /// Draws the models.
    pub fn new(params: SignParams) -> Result<SignDetector> {
        params.check()?;
        let mut models = Vec::new();
        let mut sizes = params.sizes.clone();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        sizes.dedup();
        for shape in [Shape::TriangleUp, Shape::TriangleDown, Shape::Circle] {
            for &s in &sizes {
                let m = model(shape, s, params.border, params.sigma);
                models.push((shape, s, Template::new(&m, None)?));
            }
        }
        Ok(SignDetector { params, models })
    }

    /// The parameters.
    pub fn params(&self) -> &SignParams {
        &self.params
    }

    /// Detects signs in an RGB frame, and classifies them when `db` is given.
    pub fn detect(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
        db: Option<&SignDatabase>,
    ) -> Result<Vec<Detection>> {
        crate::image::ensure_not_empty("frame", frame)?;
        let (w, h) = frame.dimensions();
        let fitting: Vec<&(Shape, u32, Template)> = self
            .models
            .iter()
            .filter(|m| m.1 <= w && m.1 <= h)
            .collect();
        if fitting.is_empty() {
            return Err(Error::invalid(
                "frame",
                format!("a {w}x{h} frame is smaller than every model"),
            ));
        }
        // One submission: colour images, every model on the red image, circles on the
        // achromatic mask.
        let mut rec = ctx.recorder();
        let f = rec.upload(frame)?;
        let red = rec.red_enhance(&f, self.params.red)?;
        let red_t: Vec<Template> = fitting.iter().map(|m| m.2.clone()).collect();
        let red_maps = rec.match_templates(&red, &red_t, Method::CCoeffNormed)?;
        let mut jobs: Vec<(Channel, Shape, u32)> =
            fitting.iter().map(|m| (Channel::Red, m.0, m.1)).collect();
        let mut maps = red_maps;
        if self.params.achromatic {
            let achro = rec.achromatic_mask(&f, self.params.achromatic_threshold)?;
            let circles: Vec<&&(Shape, u32, Template)> =
                fitting.iter().filter(|m| m.0 == Shape::Circle).collect();
            let ct: Vec<Template> = circles.iter().map(|m| m.2.clone()).collect();
            maps.extend(rec.match_templates(&achro, &ct, Method::CCoeffNormed)?);
            jobs.extend(circles.iter().map(|m| (Channel::Achromatic, m.0, m.1)));
        }
        let gray = rec.rgb_to_gray(&f)?;
        let rbs = maps
            .iter()
            .map(|m| rec.readback::<i32>(m))
            .collect::<Result<Vec<_>>>()?;
        let grb = rec.readback::<u8>(&gray)?;
        rec.submit()?;
        let thr = (self.params.detect_threshold * SCORE_ONE as f64).ceil() as i32;
        let mut found: Vec<Detection> = Vec::new();
        for ((channel, shape, s), rb) in jobs.into_iter().zip(rbs) {
            let m = rb.wait()?;
            for p in find_peaks(&m, Method::CCoeffNormed, thr, s / 2, self.params.max_signs) {
                let b = (p.x, p.y, p.x + s, p.y + s);
                // Skip places already claimed (centre inside a kept box, or a large overlap).
                let (cx, cy) = (p.x + s / 2, p.y + s / 2);
                let claimed = found.iter().any(|d| {
                    let k = d.bbox();
                    (k.0..k.2).contains(&cx) && (k.1..k.3).contains(&cy) || iou(k, b) > 0.3
                });
                if !claimed && found.len() < self.params.max_signs {
                    found.push(Detection {
                        x: p.x,
                        y: p.y,
                        size: s,
                        shape,
                        channel,
                        score: p.score as f64 / SCORE_ONE as f64,
                        class: None,
                    });
                }
            }
        }
        if let Some(db) = db {
            let g = grb.wait()?;
            let patches = found
                .iter()
                .map(|d| candidate_patch(&g, d.x, d.y, d.size, d.size))
                .collect::<Result<Vec<_>>>()?;
            if !patches.is_empty() {
                let classes = db.classify(ctx, &patches, self.params.class_threshold)?;
                for (d, c) in found.iter_mut().zip(classes) {
                    d.class = c;
                }
            }
        }
        Ok(found)
    }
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
