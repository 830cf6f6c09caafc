//! The systems: PISALA floor lines, lanes, signs, vehicles, pedestrians; the camera model;
//! and the PISALA rig and scoring that the batch evaluation uses.

use std::sync::Arc;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vehicle_vision::camera::{Camera, Distortion, Intrinsics, Pose};
use vehicle_vision::pipelines::lanes::eval::REPITCH_DEG;
use vehicle_vision::pipelines::lanes::{LaneDetector, LaneParams, Lanes};
use vehicle_vision::pipelines::pedestrians::{
    detect_pedestrians, detect_pedestrians_rgb, PedestrianParams,
};
use vehicle_vision::pipelines::pisala::eval::{self as pisala_eval, Outcome};
use vehicle_vision::pipelines::pisala::rig::{self as pisala_rig, Board, FloorLine, Rig, Suite};
use vehicle_vision::pipelines::pisala::{Line, LineDetection, LineDetector, LineParams, Polarity};
use vehicle_vision::pipelines::signs::eval::{self as signs_eval, Half, Tally};
use vehicle_vision::pipelines::signs::{
    Channel, Classification, Classifier, Detection, Shape as SignShape, SignDatabase, SignDetector,
    SignParams,
};
use vehicle_vision::pipelines::vehicles::{detect_vehicles, VehicleParams};
use vehicle_vision::{Context, Image};

use crate::arrays::{finite, gray, gray_or_rgb, invalid, out2, rgb, to_py_err, vec2, AnyU8};
use crate::PyContext;

/// A pinhole camera with Brown-Conrady distortion, posed over a flat ground.
#[pyclass(name = "Camera", module = "vehicle_vision", frozen)]
#[derive(Clone)]
pub struct PyCamera {
    pub(crate) inner: Camera,
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (
        width, height, fx, height_m, pitch_deg, *, fy = None, cx = None, cy = None,
        yaw_deg = 0.0, roll_deg = 0.0, k1 = 0.0, k2 = 0.0, p1 = 0.0, p2 = 0.0, k3 = 0.0,
        lateral_m = 0.0, longitudinal_m = 0.0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        width: u32,
        height: u32,
        fx: f64,
        height_m: f64,
        pitch_deg: f64,
        fy: Option<f64>,
        cx: Option<f64>,
        cy: Option<f64>,
        yaw_deg: f64,
        roll_deg: f64,
        k1: f64,
        k2: f64,
        p1: f64,
        p2: f64,
        k3: f64,
        lateral_m: f64,
        longitudinal_m: f64,
    ) -> PyResult<Self> {
        let cam = Camera {
            width,
            height,
            intrinsics: Intrinsics {
                fx,
                fy: fy.unwrap_or(fx),
                cx: cx.unwrap_or(width as f64 / 2.0 - 0.5),
                cy: cy.unwrap_or(height as f64 / 2.0 - 0.5),
                distortion: Distortion { k1, k2, p1, p2, k3 },
            },
            pose: Pose {
                height: height_m,
                pitch: pitch_deg.to_radians(),
                yaw: yaw_deg.to_radians(),
                roll: roll_deg.to_radians(),
                lateral: lateral_m,
                longitudinal: longitudinal_m,
            },
        };
        cam.validate().map_err(to_py_err)?;
        Ok(PyCamera { inner: cam })
    }

    /// Image width, px.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height, px.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    /// Focal length in x, px.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.intrinsics.fx
    }
    /// Focal length in y, px.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.intrinsics.fy
    }
    /// Principal point x, px.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.intrinsics.cx
    }
    /// Principal point y, px.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.intrinsics.cy
    }
    /// Height over the ground, m.
    #[getter]
    fn height_m(&self) -> f64 {
        self.inner.pose.height
    }
    /// Pitch (down), degrees.
    #[getter]
    fn pitch_deg(&self) -> f64 {
        self.inner.pose.pitch.to_degrees()
    }

    /// Every parameter as a dict, in the keyword names of the constructor (plus `width`,
    /// `height`); `Camera(**cam.to_dict())` rebuilds it. Also the layout of `vv --camera`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner;
        let (i, d, p) = (&c.intrinsics, &c.intrinsics.distortion, &c.pose);
        let o = PyDict::new(py);
        o.set_item("width", c.width)?;
        o.set_item("height", c.height)?;
        for (k, v) in [
            ("fx", i.fx),
            ("fy", i.fy),
            ("cx", i.cx),
            ("cy", i.cy),
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
            ("height_m", p.height),
            ("pitch_deg", p.pitch.to_degrees()),
            ("yaw_deg", p.yaw.to_degrees()),
            ("roll_deg", p.roll.to_degrees()),
            ("lateral_m", p.lateral),
            ("longitudinal_m", p.longitudinal),
        ] {
            o.set_item(k, v)?;
        }
        Ok(o)
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "Camera({}x{}, fx={}, fy={}, cx={}, cy={}, height_m={}, pitch_deg={:.4})",
            c.width,
            c.height,
            c.intrinsics.fx,
            c.intrinsics.fy,
            c.intrinsics.cx,
            c.intrinsics.cy,
            c.pose.height,
            c.pose.pitch.to_degrees()
        )
    }
}

/// A context borrowed for `'static` by a detector stored beside the `Arc` that owns it.
///
/// SAFETY: the detectors below hold `&'static Context` pointing into the heap allocation of
/// the `Arc` in the same struct. The allocation does not move, the struct never hands the
/// reference out, and its fields drop in declaration order, so the detector (declared
/// first) is gone before the `Arc` (declared last) can free the context.
fn pinned(ctx: &Arc<Context>) -> &'static Context {
    unsafe { &*Arc::as_ptr(ctx) }
}

fn polarity_of(name: &str) -> PyResult<Polarity> {
    match name {
        "dark" => Ok(Polarity::Dark),
        "bright" => Ok(Polarity::Bright),
        "either" => Ok(Polarity::Either),
        other => Err(invalid(
            "polarity",
            format!("{other:?} is not \"dark\", \"bright\" or \"either\""),
        )),
    }
}

fn polarity_name(p: Polarity) -> &'static str {
    match p {
        Polarity::Dark => "dark",
        Polarity::Bright => "bright",
        Polarity::Either => "either",
    }
}

fn line_dict<'py>(py: Python<'py>, l: &Option<Line>) -> PyResult<Bound<'py, PyAny>> {
    let Some(l) = l else {
        return Ok(py.None().into_bound(py));
    };
    let d = PyDict::new(py);
    d.set_item("x1", l.x1)?;
    d.set_item("y1", l.y1)?;
    d.set_item("x2", l.x2)?;
    d.set_item("y2", l.y2)?;
    d.set_item("rho_mm", l.rho_mm)?;
    d.set_item("phi_deg", l.phi_deg)?;
    d.set_item("image_line", l.image_line.to_vec())?;
    Ok(d.into_any())
}

fn detection_dict<'py>(py: Python<'py>, d: &LineDetection) -> PyResult<Bound<'py, PyDict>> {
    let o = PyDict::new(py);
    o.set_item("status", d.status.as_str())?;
    o.set_item("centre", line_dict(py, &d.centre)?)?;
    o.set_item("left", line_dict(py, &d.left)?)?;
    o.set_item("right", line_dict(py, &d.right)?)?;
    o.set_item("inliers", d.inliers.to_vec())?;
    o.set_item("strength", d.strength)?;
    o.set_item("polarity", polarity_name(d.polarity))?;
    o.set_item("pairs", d.pairs)?;
    Ok(o)
}

/// PISALA's floor-line detector for one camera (tables built and uploaded once).
#[pyclass(name = "LineDetector", module = "vehicle_vision.pisala", frozen)]
pub struct PyLineDetector {
    det: LineDetector<'static>,
    _ctx: Arc<Context>,
}

#[pymethods]
impl PyLineDetector {
    #[new]
    #[pyo3(signature = (ctx, camera, *, line_width_mm = 25.0, polarity = "dark", columns = true))]
    fn new(
        py: Python<'_>,
        ctx: &PyContext,
        camera: &PyCamera,
        line_width_mm: f64,
        polarity: &str,
        columns: bool,
    ) -> PyResult<Self> {
        let params = LineParams {
            line_width_mm: finite("line_width_mm", line_width_mm)?,
            polarity: polarity_of(polarity)?,
            columns,
            ..Default::default()
        };
        let owner = ctx.inner.clone();
        let c = pinned(&owner);
        let cam = camera.inner;
        let det = py
            .detach(|| LineDetector::new(c, &cam, params))
            .map_err(to_py_err)?;
        Ok(PyLineDetector { det, _ctx: owner })
    }

    /// Detects the line in one grey frame of the camera's size.
    fn detect<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let img = gray(frame, "frame")?;
        let d = py.detach(|| self.det.detect(&img)).map_err(to_py_err)?;
        detection_dict(py, &d)
    }

    /// Detects the line in every frame of a list, in one submission.
    fn detect_batch<'py>(
        &self,
        py: Python<'py>,
        frames: &Bound<'py, PyList>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let imgs = frames
            .iter()
            .map(|f| gray(&f, "frames"))
            .collect::<PyResult<Vec<_>>>()?;
        let refs: Vec<&Image<u8>> = imgs.iter().collect();
        let ds = py
            .detach(|| self.det.detect_batch(&refs))
            .map_err(to_py_err)?;
        ds.iter().map(|d| detection_dict(py, d)).collect()
    }
}

fn lanes_dict<'py>(py: Python<'py>, l: &Lanes) -> PyResult<Bound<'py, PyDict>> {
    let o = PyDict::new(py);
    let lines = PyList::empty(py);
    for line in &l.lines {
        let d = PyDict::new(py);
        d.set_item("near_m", (line.near.x, line.near.y))?;
        d.set_item("far_m", (line.far.x, line.far.y))?;
        d.set_item("votes", line.votes)?;
        d.set_item("image_line", (line.image.x, line.image.y, line.image.z))?;
        d.set_item("kind", line.kind.name())?;
        d.set_item("duty", line.duty)?;
        lines.append(d)?;
    }
    o.set_item("lines", lines)?;
    o.set_item("ego", l.ego)?;
    o.set_item("width_m", l.width_m)?;
    o.set_item("offset_m", l.offset_m)?;
    o.set_item("vanishing_point", l.vanishing_point.map(|v| (v.x, v.y)))?;
    o.set_item("pitch_deg", l.pitch_deg)?;
    Ok(o)
}

/// The lane detector of one camera (bird's-eye map built and uploaded once).
#[pyclass(name = "LaneDetector", module = "vehicle_vision.lanes", frozen)]
pub struct PyLaneDetector {
    det: LaneDetector<'static>,
    _ctx: Arc<Context>,
}

#[pymethods]
impl PyLaneDetector {
    #[new]
    fn new(py: Python<'_>, ctx: &PyContext, camera: &PyCamera) -> PyResult<Self> {
        let owner = ctx.inner.clone();
        let c = pinned(&owner);
        let cam = camera.inner;
        let det = py
            .detach(|| LaneDetector::new(c, &cam, LaneParams::default()))
            .map_err(to_py_err)?;
        Ok(PyLaneDetector { det, _ctx: owner })
    }

    /// Lane lines, the ego lane and the vanishing point of one frame (grey or RGB). With
    /// `repitch_deg` (default: the evaluations' 0.3°), a frame whose vanishing point puts the
    /// pitch further than that from the camera's runs again at that pitch (`vv lanes detect`
    /// and `vv lanes eval` do); `None` runs the camera's pitch only.
    #[pyo3(signature = (frame, repitch_deg = Some(REPITCH_DEG)))]
    fn detect<'py>(
        &self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        repitch_deg: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        if let Some(r) = repitch_deg {
            if finite("repitch_deg", r)? < 0.0 {
                return Err(invalid("repitch_deg", format!("{r} is negative")));
            }
        }
        let img = gray_of(frame, "frame")?;
        let l = py
            .detach(|| match repitch_deg {
                Some(r) => self.det.detect_repitched(&img, r).map(|(l, _)| l),
                None => self.det.detect(&img),
            })
            .map_err(to_py_err)?;
        lanes_dict(py, &l)
    }
}

/// A grey image from a grey or RGB array (RGB converted as `cv2.COLOR_RGB2GRAY`).
fn gray_of(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Image<u8>> {
    match gray_or_rgb(obj, arg)? {
        AnyU8::Gray(g) => Ok(g),
        AnyU8::Rgb(c) => vehicle_vision::cpu::color::to_gray(&c).map_err(to_py_err),
    }
}

/// A sign database (template images by class) loaded from a folder.
#[pyclass(name = "SignDatabase", module = "vehicle_vision.signs", frozen)]
pub struct PySignDatabase {
    inner: SignDatabase,
}

#[pymethods]
impl PySignDatabase {
    #[new]
    fn new(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| SignDatabase::load(&path)).map_err(to_py_err)?;
        Ok(PySignDatabase { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }
}

/// The traffic-sign detector (red and achromatic models matched by normalised correlation).
#[pyclass(name = "SignDetector", module = "vehicle_vision.signs", frozen)]
pub struct PySignDetector {
    inner: SignDetector,
}

#[pymethods]
impl PySignDetector {
    #[new]
    fn new(py: Python<'_>) -> PyResult<Self> {
        let inner = py
            .detach(|| SignDetector::new(SignParams::default()))
            .map_err(to_py_err)?;
        Ok(PySignDetector { inner })
    }

    /// Signs in an RGB frame; classified when a database is given.
    #[pyo3(signature = (ctx, frame, database = None))]
    fn detect<'py>(
        &self,
        py: Python<'py>,
        ctx: &PyContext,
        frame: &Bound<'py, PyAny>,
        database: Option<&PySignDatabase>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let img = rgb(frame, "frame")?;
        let c = &ctx.inner;
        let db = database.map(|d| &d.inner);
        let found = py
            .detach(|| self.inner.detect(c, &img, db))
            .map_err(to_py_err)?;
        found
            .iter()
            .map(|d| {
                let o = PyDict::new(py);
                o.set_item("x", d.x)?;
                o.set_item("y", d.y)?;
                o.set_item("size", d.size)?;
                o.set_item("bbox", d.bbox())?;
                o.set_item("shape", format!("{:?}", d.shape).to_lowercase())?;
                o.set_item("channel", format!("{:?}", d.channel).to_lowercase())?;
                o.set_item("score", d.score)?;
                o.set_item("class_id", d.class.as_ref().map(|c| c.class_id))?;
                o.set_item("confidence", d.class.as_ref().map(|c| c.confidence))?;
                Ok(o)
            })
            .collect()
    }
}

/// A sign detection back from its dict (as `SignDetector.detect` returns it).
fn sign_of(d: &Bound<'_, PyDict>) -> PyResult<Detection> {
    let get = |k: &str| {
        d.get_item(k)?
            .ok_or_else(|| invalid("detections", format!("a detection without `{k}`")))
    };
    let shape = match get("shape")?.extract::<String>()?.as_str() {
        "circle" => SignShape::Circle,
        "triangleup" => SignShape::TriangleUp,
        "triangledown" => SignShape::TriangleDown,
        "disc" => SignShape::Disc,
        other => return Err(invalid("detections", format!("shape {other:?}"))),
    };
    let channel = match get("channel")?.extract::<String>()?.as_str() {
        "red" => Channel::Red,
        "achromatic" => Channel::Achromatic,
        other => return Err(invalid("detections", format!("channel {other:?}"))),
    };
    let class = match get("class_id")?.extract::<Option<u32>>()? {
        Some(class_id) => Some(Classification {
            class_id,
            confidence: get("confidence")?.extract::<Option<f64>>()?.unwrap_or(0.0),
            entry: 0,
            by: Classifier::Correlation,
        }),
        None => None,
    };
    Ok(Detection {
        x: get("x")?.extract()?,
        y: get("y")?.extract()?,
        size: get("size")?.extract()?,
        shape,
        channel,
        score: get("score")?.extract()?,
        class,
    })
}

/// Scores sign detections as `vv signs eval` does (red-bordered signs in scope, IoU >= 0.5,
/// matched greedily by score; a false detection overlaps no labelled sign): `frames` is a list
/// of `(file name, detections)` (the dicts of `SignDetector.detect`), `gt_txt` a GTSDB
/// `gt.txt`. Returns `{"design", "report", "all"}` (the frame-number split of the
/// evaluation), each `{frames, red_signs, red_found, recall, target_signs, target_found,
/// false_detections, false_per_frame, precision, classified, classified_right}`.
#[pyfunction]
fn signs_tally<'py>(
    py: Python<'py>,
    frames: Vec<(String, Vec<Bound<'py, PyDict>>)>,
    gt_txt: std::path::PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let gt = signs_eval::load_gt(&gt_txt).map_err(to_py_err)?;
    let mut tallies = [Tally::default(), Tally::default(), Tally::default()];
    for (file, dets) in &frames {
        let dets = dets.iter().map(sign_of).collect::<PyResult<Vec<_>>>()?;
        let signs: Vec<&signs_eval::GtSign> = gt.iter().filter(|g| &g.file == file).collect();
        let half = match Half::of(file) {
            Half::Design => 0,
            Half::Report => 1,
        };
        tallies[half].add(&signs, &dets);
        tallies[2].add(&signs, &dets);
    }
    let out = PyDict::new(py);
    for (name, t) in ["design", "report", "all"].into_iter().zip(&tallies) {
        let d = PyDict::new(py);
        let (red_signs, red_found) = t.red();
        d.set_item("frames", t.frames)?;
        d.set_item("red_signs", red_signs)?;
        d.set_item("red_found", red_found)?;
        d.set_item("recall", t.recall())?;
        d.set_item("target_signs", t.target.0)?;
        d.set_item("target_found", t.target.1)?;
        d.set_item("false_detections", t.false_detections)?;
        d.set_item("false_per_frame", t.false_per_frame())?;
        d.set_item("precision", t.precision())?;
        d.set_item("classified", t.classified.0)?;
        d.set_item("classified_right", t.classified.1)?;
        out.set_item(name, d)?;
    }
    Ok(out)
}

/// Vehicles in a frame (grey or RGB) of the camera's size.
#[pyfunction]
#[pyo3(signature = (ctx, frame, camera))]
fn vehicles_detect<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    frame: &Bound<'py, PyAny>,
    camera: &PyCamera,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let img = gray_of(frame, "frame")?;
    let c = &ctx.inner;
    let cam = &camera.inner;
    let found = py
        .detach(|| detect_vehicles(c, &img, cam, &VehicleParams::default()))
        .map_err(to_py_err)?;
    found
        .iter()
        .map(|v| {
            let o = PyDict::new(py);
            o.set_item("bbox", v.bbox)?;
            o.set_item("energy", v.energy)?;
            o.set_item("confidence", v.confidence)?;
            o.set_item("in_ego_lane", v.in_ego_lane)?;
            Ok(o)
        })
        .collect()
}

/// Pedestrians in a grey (or RGB) frame, with the right image of a stereo pair when given (a
/// monocular RGB frame's appearance stage sees its colours).
#[pyfunction]
#[pyo3(signature = (ctx, left, camera, right = None, *, baseline_m = None, min_score = None))]
fn pedestrians_detect<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    left: &Bound<'py, PyAny>,
    camera: &PyCamera,
    right: Option<&Bound<'py, PyAny>>,
    baseline_m: Option<f64>,
    min_score: Option<f64>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    // A colour frame without a right image goes to the appearance stage in colour.
    let (l, colour) = match gray_or_rgb(left, "left")? {
        AnyU8::Rgb(c) if right.is_none() => (
            vehicle_vision::cpu::color::to_gray(&c).map_err(to_py_err)?,
            Some(c),
        ),
        AnyU8::Rgb(c) => (
            vehicle_vision::cpu::color::to_gray(&c).map_err(to_py_err)?,
            None,
        ),
        AnyU8::Gray(g) => (g, None),
    };
    let r = right.map(|r| gray_of(r, "right")).transpose()?;
    let mut p = if r.is_some() {
        PedestrianParams::default()
    } else {
        PedestrianParams::monocular()
    };
    if let Some(b) = baseline_m {
        p.baseline_m = b;
    }
    if let Some(s) = min_score {
        p.min_score = s;
    }
    let c = &ctx.inner;
    let cam = &camera.inner;
    let found = py
        .detach(|| match &colour {
            Some(rgb) => detect_pedestrians_rgb(c, rgb, None, cam, &p),
            None => detect_pedestrians(c, &l, r.as_ref(), cam, &p),
        })
        .map_err(to_py_err)?;
    found
        .iter()
        .map(|f| {
            let o = PyDict::new(py);
            let pts: Vec<i32> = f.contour.iter().flat_map(|&(x, y)| [x, y]).collect();
            o.set_item("contour", vec2(py, f.contour.len(), 2, pts))?;
            o.set_item("bbox", f.bbox)?;
            o.set_item("distance_m", f.distance_m)?;
            o.set_item("axis_x", f.axis_x)?;
            o.set_item("in_path", f.in_path)?;
            o.set_item("score", f.score)?;
            Ok(o)
        })
        .collect()
}

fn suite_of(name: &str) -> PyResult<Suite> {
    Suite::from_name(name).ok_or_else(|| {
        invalid(
            "suite",
            format!("{name:?} is not nominal, cell, clutter, colours or wear"),
        )
    })
}

fn board_of(name: &str) -> PyResult<Board> {
    match name {
        "white" => Ok(Board::White),
        "grey" => Ok(Board::Grey),
        "dark" => Ok(Board::Dark),
        other => Err(invalid(
            "board",
            format!("{other:?} is not white, grey or dark"),
        )),
    }
}

/// Renders the 165 experiments of the PISALA rig (suite, board, seed) as a list of dicts:
/// `index`, `rx_mm`, `psi_deg`, `image` (grey `uint8`), `rho_mm`, `phi_deg` (the truth).
#[pyfunction]
#[pyo3(signature = (suite = "nominal", board = "white", seed = 0))]
fn pisala_render<'py>(
    py: Python<'py>,
    suite: &str,
    board: &str,
    seed: u64,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let rig = Rig::new(suite_of(suite)?, board_of(board)?, seed);
    let exps = pisala_rig::experiments();
    let frames = py.detach(|| pisala_eval::render_all(&exps, &|e| rig.frame(e)));
    frames
        .into_iter()
        .map(|f| {
            let o = PyDict::new(py);
            o.set_item("index", f.experiment.index)?;
            o.set_item("rx_mm", f.experiment.rx_mm)?;
            o.set_item("psi_deg", f.experiment.psi_deg)?;
            o.set_item("rho_mm", f.truth.rho_mm)?;
            o.set_item("phi_deg", f.truth.phi_deg)?;
            o.set_item("image", out2(py, f.image))?;
            Ok(o)
        })
        .collect()
}

/// The camera and detector settings the PISALA evaluation uses for a suite:
/// `(camera, line_width_mm, polarity)`.
#[pyfunction]
#[pyo3(signature = (suite = "nominal", board = "white", seed = 0))]
fn pisala_rig_setup(
    suite: &str,
    board: &str,
    seed: u64,
) -> PyResult<(PyCamera, f64, &'static str)> {
    let s = suite_of(suite)?;
    let rig = Rig::new(s, board_of(board)?, seed);
    let p = pisala_eval::detector_params(s, rig.geometry());
    Ok((
        PyCamera {
            inner: rig.calibrated_camera(),
        },
        p.line_width_mm,
        polarity_name(p.polarity),
    ))
}

/// One frame for [`pisala_tables`]: `(rx_mm, psi_deg, truth rho_mm, truth phi_deg, found
/// rho_mm, found phi_deg)`.
type PisalaRow = (f64, f64, f64, f64, Option<f64>, Option<f64>);

/// PISALA's table rows (Tables 1-2: small, medium, large subsets) from per-frame results:
/// each row `(rx_mm, psi_deg, truth_rho_mm, truth_phi_deg, found_rho_mm or None,
/// found_phi_deg or None)`. Returns `{subset: {n_images, tp, fp, n, high, medium, low,
/// strict_high, strict_medium, strict_low, median_rho_mm, p95_rho_mm, median_phi_deg,
/// p95_phi_deg}}`, rates in percent, scored as `vv pisala eval` does.
#[pyfunction]
fn pisala_tables<'py>(py: Python<'py>, rows: Vec<PisalaRow>) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for subset in pisala_eval::SUBSETS {
        let outcomes: Vec<Outcome> = rows
            .iter()
            .filter(|r| {
                let e = pisala_rig::Experiment {
                    index: 0,
                    rx_mm: r.0,
                    psi_deg: r.1,
                };
                pisala_eval::in_subset(&e, subset)
            })
            .map(|r| {
                let truth = FloorLine {
                    rho_mm: r.2,
                    phi_deg: r.3,
                };
                let found = match (r.4, r.5) {
                    (Some(rho_mm), Some(phi_deg)) => Some(FloorLine { rho_mm, phi_deg }),
                    _ => None,
                };
                pisala_eval::score(found, &truth)
            })
            .collect();
        let s = pisala_eval::stats(&outcomes);
        let d = PyDict::new(py);
        d.set_item("n_images", s.n_images)?;
        for (k, v) in [
            ("tp", s.tp),
            ("fp", s.fp),
            ("n", s.n),
            ("high", s.high),
            ("medium", s.medium),
            ("low", s.low),
            ("strict_high", s.strict_high),
            ("strict_medium", s.strict_medium),
            ("strict_low", s.strict_low),
            ("median_rho_mm", s.median_rho_mm),
            ("p95_rho_mm", s.p95_rho_mm),
            ("median_phi_deg", s.median_phi_deg),
            ("p95_phi_deg", s.p95_phi_deg),
        ] {
            d.set_item(k, v)?;
        }
        out.set_item(subset, d)?;
    }
    Ok(out)
}

/// Adds the pipeline classes and functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCamera>()?;
    m.add_class::<PyLineDetector>()?;
    m.add_class::<PyLaneDetector>()?;
    m.add_class::<PySignDatabase>()?;
    m.add_class::<PySignDetector>()?;
    m.add_function(wrap_pyfunction!(vehicles_detect, m)?)?;
    m.add_function(wrap_pyfunction!(signs_tally, m)?)?;
    m.add_function(wrap_pyfunction!(pedestrians_detect, m)?)?;
    m.add_function(wrap_pyfunction!(pisala_render, m)?)?;
    m.add_function(wrap_pyfunction!(pisala_rig_setup, m)?)?;
    m.add_function(wrap_pyfunction!(pisala_tables, m)?)?;
    Ok(())
}
