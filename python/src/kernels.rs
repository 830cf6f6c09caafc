//! The kernel families, named and ordered like OpenCV's functions where OpenCV has them.

use numpy::{PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use vehicle_vision::cpu::corners::{CornerParams, Measure, SelectParams};
use vehicle_vision::cpu::correlation::Method;
use vehicle_vision::cpu::flow::FlowParams;
use vehicle_vision::cpu::hough::{HoughParams, SegmentParams};
use vehicle_vision::cpu::morphology::{MorphOp, StructuringElement};
use vehicle_vision::cpu::remap::{Interp, RemapBorder, RemapMap};
use vehicle_vision::cpu::stereo::{PreFilter, StereoBmParams};
use vehicle_vision::{Border, Image};

use crate::arrays::{
    f32_values, finite, gray, gray_or_rgb, invalid, out2, out3, rgb, rows3, to_py_err, vec2, AnyU8,
};
use crate::PyContext;

/// `(width, height)` from an int or a pair.
fn pair_u32(arg: &str, v: &Bound<'_, PyAny>) -> PyResult<(u32, u32)> {
    if let Ok(k) = v.extract::<i64>() {
        let k = u32::try_from(k).map_err(|_| invalid(arg, format!("{k} is out of range")))?;
        return Ok((k, k));
    }
    let (w, h): (i64, i64) = v
        .extract()
        .map_err(|_| invalid(arg, "expected an int or a (width, height) pair"))?;
    let c = |x: i64| u32::try_from(x).map_err(|_| invalid(arg, format!("{x} is out of range")));
    Ok((c(w)?, c(h)?))
}

/// The element of `shape` and `ksize` (default 3 x 3, as the functions' signatures say).
fn structuring(shape: &str, ksize: Option<&Bound<'_, PyAny>>) -> PyResult<StructuringElement> {
    let (w, h) = match ksize {
        Some(k) => pair_u32("ksize", k)?,
        None => (3, 3),
    };
    match shape {
        "rect" => Ok(StructuringElement::rect(w, h)),
        "cross" => Ok(StructuringElement::cross(w, h)),
        other => Err(invalid(
            "shape",
            format!("{other:?} is not \"rect\" or \"cross\""),
        )),
    }
}

fn morph_op(op: &Bound<'_, PyAny>) -> PyResult<MorphOp> {
    // OpenCV's MORPH_* codes, or their names.
    if let Ok(code) = op.extract::<i64>() {
        return Ok(match code {
            0 => MorphOp::Erode,
            1 => MorphOp::Dilate,
            2 => MorphOp::Open,
            3 => MorphOp::Close,
            4 => MorphOp::Gradient,
            5 => MorphOp::TopHat,
            6 => MorphOp::BlackHat,
            c => {
                return Err(invalid(
                    "op",
                    format!("{c} is not an OpenCV MORPH_* code 0..6"),
                ))
            }
        });
    }
    let name: String = op
        .extract()
        .map_err(|_| invalid("op", "expected a name or a cv2.MORPH_* code"))?;
    Ok(match name.as_str() {
        "erode" => MorphOp::Erode,
        "dilate" => MorphOp::Dilate,
        "open" => MorphOp::Open,
        "close" => MorphOp::Close,
        "gradient" => MorphOp::Gradient,
        "tophat" => MorphOp::TopHat,
        "blackhat" => MorphOp::BlackHat,
        other => {
            return Err(invalid(
                "op",
                format!("{other:?} is not a morphology operation"),
            ))
        }
    })
}

fn run_morph<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    op: MorphOp,
    shape: &str,
    ksize: Option<&Bound<'py, PyAny>>,
    iterations: u32,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let img = gray(img, "img")?;
    let se = structuring(shape, ksize)?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::morphology::morphology(c, &img, op, se, iterations))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

/// Erosion (minimum over the structuring element), as `cv2.erode(img,
/// cv2.getStructuringElement(shape, ksize), iterations=iterations)` byte for byte.
///
/// `img`: uint8 H x W. `shape`: "rect" or "cross". `ksize`: (width, height) in px, or one int
/// (default 3 x 3). `iterations`: >= 0. Returns uint8 H x W. Borders as OpenCV's default
/// (outside pixels never win).
#[pyfunction]
#[pyo3(signature = (ctx, img, shape = "rect", ksize = None, iterations = 1))]
fn erode<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    shape: &str,
    ksize: Option<&Bound<'py, PyAny>>,
    iterations: u32,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    run_morph(py, ctx, img, MorphOp::Erode, shape, ksize, iterations)
}

/// Dilation (maximum over the structuring element), as `cv2.dilate` byte for byte;
/// arguments as `erode`.
#[pyfunction]
#[pyo3(signature = (ctx, img, shape = "rect", ksize = None, iterations = 1))]
fn dilate<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    shape: &str,
    ksize: Option<&Bound<'py, PyAny>>,
    iterations: u32,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    run_morph(py, ctx, img, MorphOp::Dilate, shape, ksize, iterations)
}

/// `cv2.morphologyEx` byte for byte: `op` is "erode", "dilate", "open", "close",
/// "gradient", "tophat", "blackhat" or a `cv2.MORPH_*` code; other arguments as `erode`.
#[pyfunction]
#[pyo3(signature = (ctx, img, op, shape = "rect", ksize = None, iterations = 1))]
fn morphology_ex<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    op: &Bound<'py, PyAny>,
    shape: &str,
    ksize: Option<&Bound<'py, PyAny>>,
    iterations: u32,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let op = morph_op(op)?;
    run_morph(py, ctx, img, op, shape, ksize, iterations)
}

/// Gaussian blur, as `cv2.GaussianBlur(img, (k, k), sigma_x)` byte for byte
/// (reflect-101 border).
///
/// `ksize`: 3, 5 or 7 (an int or a square pair). `sigma_x`: px, 0 derives it from the size as
/// OpenCV does. Returns uint8 H x W.
#[pyfunction]
#[pyo3(signature = (ctx, img, ksize, sigma_x = 0.0))]
fn gaussian_blur<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    ksize: &Bound<'py, PyAny>,
    sigma_x: f64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (w, h) = pair_u32("ksize", ksize)?;
    if w != h {
        return Err(invalid(
            "ksize",
            format!("only square kernels, got ({w}, {h})"),
        ));
    }
    let sigma = finite("sigma_x", sigma_x)?;
    let img = gray(img, "img")?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::filter::gaussian_blur(c, &img, w, sigma))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

fn border_of(name: &str) -> PyResult<Border> {
    match name {
        "reflect101" | "default" => Ok(Border::Reflect101),
        "replicate" => Ok(Border::Replicate),
        other => Err(invalid(
            "border",
            format!("{other:?} is not \"reflect101\" or \"replicate\""),
        )),
    }
}

/// Sobel derivative into int16 without scaling, as `cv2.Sobel(img, cv2.CV_16S, dx, dy,
/// ksize=3, borderType=...)` byte for byte. `dx`, `dy`: orders 0 or 1 (not both 0); `ksize`: 3;
/// `border`: "reflect101" (OpenCV's default) or "replicate". Returns int16 H x W.
#[pyfunction]
#[pyo3(signature = (ctx, img, dx, dy, ksize = 3, border = "reflect101"))]
fn sobel<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    dx: u32,
    dy: u32,
    ksize: u32,
    border: &str,
) -> PyResult<Bound<'py, PyArray2<i16>>> {
    let b = border_of(border)?;
    let img = gray(img, "img")?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::filter::sobel(c, &img, dx, dy, ksize, b))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

/// Gaussian pyramid step down, as `cv2.pyrDown` byte for byte: uint8 of
/// ((W + 1) / 2) x ((H + 1) / 2).
#[pyfunction]
#[pyo3(signature = (ctx, img))]
fn pyr_down<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let img = gray(img, "img")?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::filter::pyr_down(c, &img))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

/// Canny edges, as `cv2.Canny(img, low, high, L2gradient=l2)` byte for byte (3 x 3 Sobel).
/// `low`, `high`: gradient thresholds (finite, low <= high). Returns uint8 H x W, 255 on edges.
#[pyfunction]
#[pyo3(signature = (ctx, img, low, high, l2 = false))]
fn canny<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    low: f64,
    high: f64,
    l2: bool,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let img = gray(img, "img")?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::canny::canny(c, &img, low, high, l2))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

/// Colour conversions: OpenCV's code numbers or names.
#[derive(Clone, Copy)]
enum Conversion {
    Gray { bgr: bool },
    Hsv { bgr: bool },
}

fn conversion(code: &Bound<'_, PyAny>) -> PyResult<Conversion> {
    if let Ok(n) = code.extract::<i64>() {
        return Ok(match n {
            6 => Conversion::Gray { bgr: true },
            7 => Conversion::Gray { bgr: false },
            40 => Conversion::Hsv { bgr: true },
            41 => Conversion::Hsv { bgr: false },
            other => {
                return Err(invalid(
                    "code",
                    format!(
                        "{other} is not one of cv2.COLOR_BGR2GRAY (6), COLOR_RGB2GRAY (7), \
                         COLOR_BGR2HSV (40), COLOR_RGB2HSV (41)"
                    ),
                ))
            }
        });
    }
    let name: String = code
        .extract()
        .map_err(|_| invalid("code", "expected a cv2.COLOR_* code or its name"))?;
    Ok(
        match name.to_ascii_uppercase().trim_start_matches("COLOR_") {
            "BGR2GRAY" => Conversion::Gray { bgr: true },
            "RGB2GRAY" => Conversion::Gray { bgr: false },
            "BGR2HSV" => Conversion::Hsv { bgr: true },
            "RGB2HSV" => Conversion::Hsv { bgr: false },
            other => {
                return Err(invalid(
                    "code",
                    format!("{other:?} is not BGR2GRAY, RGB2GRAY, BGR2HSV or RGB2HSV"),
                ))
            }
        },
    )
}

fn swap_rb(img: &mut Image<[u8; 3]>) {
    for p in img.as_mut_slice() {
        p.swap(0, 2);
    }
}

/// Colour conversion, as `cv2.cvtColor` byte for byte. `code`: "RGB2GRAY", "BGR2GRAY",
/// "RGB2HSV", "BGR2HSV" or the `cv2.COLOR_*` number. `img`: uint8 H x W x 3. Returns uint8
/// H x W (grey) or H x W x 3 (HSV, H in 0..180).
#[pyfunction]
#[pyo3(signature = (ctx, img, code))]
fn cvt_color<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    code: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let conv = conversion(code)?;
    let mut img = rgb(img, "img")?;
    let c = &ctx.inner;
    match conv {
        Conversion::Gray { bgr } => {
            if bgr {
                swap_rb(&mut img);
            }
            let out = py
                .detach(|| vehicle_vision::color::to_gray(c, &img))
                .map_err(to_py_err)?;
            Ok(out2(py, out).into_any())
        }
        Conversion::Hsv { bgr } => {
            if bgr {
                swap_rb(&mut img);
            }
            let out = py
                .detach(|| vehicle_vision::color::to_hsv(c, &img))
                .map_err(to_py_err)?;
            Ok(out3(py, out).into_any())
        }
    }
}

fn bound3(arg: &str, v: &Bound<'_, PyAny>) -> PyResult<[u8; 3]> {
    let one = |x: i64| u8::try_from(x).map_err(|_| invalid(arg, format!("{x} is not in 0..=255")));
    if let Ok(x) = v.extract::<i64>() {
        let x = one(x)?;
        return Ok([x; 3]);
    }
    let xs: Vec<i64> = v
        .extract()
        .map_err(|_| invalid(arg, "expected an int or a sequence of 3 ints"))?;
    match xs.as_slice() {
        [a] => Ok([one(*a)?; 3]),
        [a, b, c] | [a, b, c, _] => Ok([one(*a)?, one(*b)?, one(*c)?]),
        _ => Err(invalid(
            arg,
            format!("expected 1 or 3 values, got {}", xs.len()),
        )),
    }
}

/// `cv2.inRange` byte for byte: 255 where every channel lies in [lowerb, upperb].
/// `img`: uint8 H x W or H x W x 3; bounds: an int or 3 ints in 0..=255. Returns uint8 H x W.
#[pyfunction]
#[pyo3(signature = (ctx, img, lowerb, upperb))]
fn in_range<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    lowerb: &Bound<'py, PyAny>,
    upperb: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let (lo, hi) = (bound3("lowerb", lowerb)?, bound3("upperb", upperb)?);
    let c = &ctx.inner;
    let out = match gray_or_rgb(img, "img")? {
        AnyU8::Rgb(img) => py.detach(|| vehicle_vision::color::in_range(c, &img, lo, hi)),
        AnyU8::Gray(img) => py.detach(|| c.run(&img, |r, i| r.in_range_gray(i, lo[0], hi[0]))),
    }
    .map_err(to_py_err)?;
    Ok(out2(py, out))
}

fn interp_of(v: &Bound<'_, PyAny>) -> PyResult<Interp> {
    if let Ok(n) = v.extract::<i64>() {
        return match n {
            0 => Ok(Interp::Nearest),
            1 => Ok(Interp::Bilinear),
            o => Err(invalid(
                "interpolation",
                format!("{o} is not cv2.INTER_NEAREST (0) or cv2.INTER_LINEAR (1)"),
            )),
        };
    }
    match v.extract::<String>().as_deref() {
        Ok("nearest") => Ok(Interp::Nearest),
        Ok("linear") => Ok(Interp::Bilinear),
        _ => Err(invalid(
            "interpolation",
            "expected \"nearest\", \"linear\" or 0 / 1",
        )),
    }
}

/// The border of `border_mode` (default constant) with `border_value`.
fn remap_border(mode: Option<&Bound<'_, PyAny>>, value: i64) -> PyResult<RemapBorder> {
    let v = u8::try_from(value)
        .map_err(|_| invalid("border_value", format!("{value} is not in 0..=255")))?;
    let Some(mode) = mode else {
        return Ok(RemapBorder::Constant(v));
    };
    let name = match mode.extract::<i64>() {
        Ok(0) => "constant".to_string(),
        Ok(1) => "replicate".to_string(),
        Ok(o) => {
            return Err(invalid(
                "border_mode",
                format!("{o} is not cv2.BORDER_CONSTANT (0) or cv2.BORDER_REPLICATE (1)"),
            ))
        }
        Err(_) => mode
            .extract::<String>()
            .map_err(|_| invalid("border_mode", "expected \"constant\" or \"replicate\""))?,
    };
    match name.as_str() {
        "constant" => Ok(RemapBorder::Constant(v)),
        "replicate" => Ok(RemapBorder::Replicate),
        other => Err(invalid(
            "border_mode",
            format!("{other:?} is not \"constant\" or \"replicate\""),
        )),
    }
}

/// `cv2.remap` of a grey image through float32 maps (`map_x`, `map_y`: H_out x W_out,
/// source positions in px), with the maps rounded to 1/32 px as `cv2.convertMaps(..., CV_16SC2)`
/// does: byte for byte equal to `cv2.remap` through those fixed-point maps. (OpenCV 5's remap on
/// float maps interpolates in float and differs from its own fixed-point path by up to 3 on
/// about 2% of pixels.) `interpolation`: "linear" / `cv2.INTER_LINEAR` (default) or "nearest";
/// `border_mode`: "constant" (default, with `border_value`) or "replicate". NaN positions read
/// the border. Returns uint8 H_out x W_out.
#[pyfunction]
#[pyo3(signature = (ctx, img, map_x, map_y, interpolation = None, border_mode = None, border_value = 0))]
#[allow(clippy::too_many_arguments)]
fn remap<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    map_x: &Bound<'py, PyAny>,
    map_y: &Bound<'py, PyAny>,
    interpolation: Option<&Bound<'py, PyAny>>,
    border_mode: Option<&Bound<'py, PyAny>>,
    border_value: i64,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let interp = match interpolation {
        Some(v) => interp_of(v)?,
        None => Interp::Bilinear,
    };
    let border = remap_border(border_mode, border_value)?;
    let (mx, sx) = f32_values(map_x, "map_x", &[2], "H x W")?;
    let (my, sy) = f32_values(map_y, "map_y", &[2], "H x W")?;
    if sx != sy {
        return Err(invalid(
            "map_y",
            format!("shape {sy:?} differs from map_x's {sx:?}"),
        ));
    }
    let img = gray(img, "img")?;
    let (h, w) = (sx[0] as u32, sx[1] as u32);
    let map = RemapMap::from_float(w, h, &mx, &my).map_err(to_py_err)?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::remap::remap(c, &img, &map, interp, border))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

fn hough_params(rho: f64, theta: f64, threshold: i64, max_lines: usize) -> PyResult<HoughParams> {
    let threshold = u32::try_from(threshold)
        .map_err(|_| invalid("threshold", format!("{threshold} is negative or too large")))?;
    Ok(HoughParams {
        rho_step: finite("rho", rho)?,
        theta_step: finite("theta", theta)?,
        threshold,
        max_lines,
        ..Default::default()
    })
}

/// Standard Hough lines of a binary edge image: float32 N x 1 x 3 rows (rho px,
/// theta rad, votes), strongest first, as `cv2.HoughLinesWithAccumulator` lays them out (an
/// empty 0 x 1 x 3 array, never None, when there are none). Peaks are local maxima of a 3 x 3
/// bin window (OpenCV keeps 4-neighbour maxima), so the lists agree line for line within one
/// bin but not in count. `rho`: px (>= 0.5), `theta`: rad, `threshold`: least votes,
/// `max_lines`: most lines returned.
#[pyfunction]
#[pyo3(signature = (ctx, edges, rho, theta, threshold, max_lines = 100))]
fn hough_lines<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    edges: &Bound<'py, PyAny>,
    rho: f64,
    theta: f64,
    threshold: i64,
    max_lines: usize,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let p = hough_params(rho, theta, threshold, max_lines)?;
    let edges = gray(edges, "edges")?;
    let c = &ctx.inner;
    let (lines, _) = py
        .detach(|| vehicle_vision::hough::hough_lines(c, &edges, &p, None))
        .map_err(to_py_err)?;
    let rows: Vec<[f32; 3]> = lines
        .iter()
        .map(|l| [l.rho as f32, l.theta as f32, l.votes as f32])
        .collect();
    Ok(rows3(py, &rows))
}

/// Line segments along the Hough lines (gaps up to `max_line_gap` px bridged,
/// segments shorter than `min_line_length` px dropped): int32 N x 1 x 4 rows (x1, y1, x2, y2),
/// OpenCV's `HoughLinesP` layout. Deterministic (not OpenCV's randomised progressive
/// transform, so the segments differ from `cv2.HoughLinesP`'s).
#[pyfunction]
#[pyo3(signature = (ctx, edges, rho, theta, threshold, min_line_length = 0, max_line_gap = 0, max_lines = 100))]
#[allow(clippy::too_many_arguments)]
fn hough_segments<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    edges: &Bound<'py, PyAny>,
    rho: f64,
    theta: f64,
    threshold: i64,
    min_line_length: u32,
    max_line_gap: u32,
    max_lines: usize,
) -> PyResult<Bound<'py, PyArray3<i32>>> {
    let p = hough_params(rho, theta, threshold, max_lines)?;
    let sp = SegmentParams::new(p, min_line_length, max_line_gap);
    let edges = gray(edges, "edges")?;
    let c = &ctx.inner;
    let segs = py
        .detach(|| vehicle_vision::hough::hough_segments(c, &edges, &sp, None))
        .map_err(to_py_err)?;
    let rows: Vec<[i32; 4]> = segs
        .iter()
        .map(|s| [s.x1 as i32, s.y1 as i32, s.x2 as i32, s.y2 as i32])
        .collect();
    Ok(rows3(py, &rows))
}

/// Block-matching disparity, as `cv2.StereoBM_create(num_disparities, block_size)`
/// with the setters for the other arguments, `.compute(left, right)`: byte for byte on the
/// tested configurations (int16 H x W, disparity x 16, (min_disparity - 1) x 16 where invalid).
/// Known difference: with `min_disparity > 0`, OpenCV keeps a disparity at a few pixels of the
/// first columns that are marked invalid here. `prefilter`: "xsobel" or "normalized".
#[pyfunction]
#[pyo3(signature = (
    ctx, left, right, num_disparities = 64, block_size = 21, min_disparity = 0,
    prefilter = "xsobel", prefilter_size = 9, prefilter_cap = 31, texture_threshold = 10,
    uniqueness_ratio = 15, disp12_max_diff = -1, speckle_window_size = 0, speckle_range = 0
))]
#[allow(clippy::too_many_arguments)]
fn stereo_bm<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
    num_disparities: i32,
    block_size: i32,
    min_disparity: i32,
    prefilter: &str,
    prefilter_size: i32,
    prefilter_cap: i32,
    texture_threshold: i32,
    uniqueness_ratio: i32,
    disp12_max_diff: i32,
    speckle_window_size: i32,
    speckle_range: i32,
) -> PyResult<Bound<'py, PyArray2<i16>>> {
    let prefilter = match prefilter {
        "xsobel" => PreFilter::XSobel,
        "normalized" => PreFilter::NormalizedResponse,
        other => {
            return Err(invalid(
                "prefilter",
                format!("{other:?} is not \"xsobel\" or \"normalized\""),
            ))
        }
    };
    let p = StereoBmParams {
        min_disparity,
        num_disparities,
        block_size,
        prefilter,
        prefilter_size,
        prefilter_cap,
        texture_threshold,
        uniqueness_ratio,
        disp12_max_diff,
        speckle_window_size,
        speckle_range,
    };
    let (l, r) = (gray(left, "left")?, gray(right, "right")?);
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::stereo::stereo_bm(c, &l, &r, &p))
        .map_err(to_py_err)?;
    Ok(out2(py, out))
}

fn method_of(v: &Bound<'_, PyAny>) -> PyResult<Method> {
    if let Ok(n) = v.extract::<i64>() {
        return usize::try_from(n)
            .ok()
            .and_then(|i| Method::ALL.get(i).copied())
            .ok_or_else(|| invalid("method", format!("{n} is not a cv2.TM_* code 0..5")));
    }
    let name: String = v
        .extract()
        .map_err(|_| invalid("method", "expected a cv2.TM_* code or its name"))?;
    let names = [
        "sqdiff",
        "sqdiff_normed",
        "ccorr",
        "ccorr_normed",
        "ccoeff",
        "ccoeff_normed",
    ];
    let key = name.to_ascii_lowercase();
    let key = key.trim_start_matches("tm_");
    names
        .iter()
        .position(|n| *n == key)
        .map(|i| Method::ALL[i])
        .ok_or_else(|| invalid("method", format!("{name:?} is not a TM_* method")))
}

/// Template matching, as `cv2.matchTemplate(img, templ, method, mask=mask)`:
/// float32 (H - h + 1) x (W - w + 1). `method`: a `cv2.TM_*` code 0..5 or its name. Scores are
/// computed exactly in integers (the normalised ones in 1/32768 steps), so they agree with
/// OpenCV's float32 to about 1e-4 where windows have contrast and equal the exact sums where
/// OpenCV rounds; a flat window scores 0 in the normalised methods.
#[pyfunction]
#[pyo3(signature = (ctx, img, templ, method, mask = None))]
fn match_template<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    templ: &Bound<'py, PyAny>,
    method: &Bound<'py, PyAny>,
    mask: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let m = method_of(method)?;
    let img = gray(img, "img")?;
    let templ = gray(templ, "templ")?;
    let mask = mask.map(|k| gray(k, "mask")).transpose()?;
    let c = &ctx.inner;
    let out = py
        .detach(|| vehicle_vision::correlation::match_template(c, &img, &templ, m, mask.as_ref()))
        .map_err(to_py_err)?;
    let normed = matches!(
        m,
        Method::SqDiffNormed | Method::CCorrNormed | Method::CCoeffNormed
    );
    let one = vehicle_vision::cpu::correlation::SCORE_ONE as f32;
    let (w, h) = out.dimensions();
    let scores: Vec<f32> = out
        .as_slice()
        .iter()
        .map(|&s| if normed { s as f32 / one } else { s as f32 })
        .collect();
    Ok(vec2(py, h as usize, w as usize, scores))
}

/// Euclidean distance of every pixel to the nearest zero pixel, as
/// `cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)` (float32 H x W): exact
/// squared distances in integers, then a correctly rounded square root. Without any zero pixel
/// every distance is inf (OpenCV returns 1.8e19).
#[pyfunction]
#[pyo3(signature = (ctx, src))]
fn distance_transform<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    src: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let src = gray(src, "src")?;
    // OpenCV measures to the nearest zero pixel; the kernel to the nearest non-zero one.
    let (w, h) = src.dimensions();
    let zeros = Image::from_vec(
        w,
        h,
        src.as_slice()
            .iter()
            .map(|&v| if v == 0 { 255 } else { 0 })
            .collect(),
    )
    .map_err(to_py_err)?;
    let c = &ctx.inner;
    let sq = py
        .detach(|| vehicle_vision::distance::distance_transform(c, &zeros))
        .map_err(to_py_err)?;
    let far = vehicle_vision::distance::FAR;
    let d: Vec<f32> = sq
        .as_slice()
        .iter()
        .map(|&s| {
            if s >= far {
                f32::INFINITY
            } else {
                (s as f64).sqrt() as f32
            }
        })
        .collect();
    Ok(vec2(py, h as usize, w as usize, d))
}

/// Shi-Tomasi (or Harris) corners, as `cv2.goodFeaturesToTrack(img,
/// max_corners, quality_level, min_distance, blockSize=block_size, useHarrisDetector=...,
/// k=k)`: float32 N x 1 x 2 (x, y), strongest first. Responses are exact integers, so >= 95% of
/// OpenCV's corners are found within 1 px (not byte for byte). `max_corners` <= 0: no limit.
#[pyfunction]
#[pyo3(signature = (
    ctx, img, max_corners, quality_level, min_distance, block_size = 3,
    use_harris_detector = false, k = 0.04
))]
#[allow(clippy::too_many_arguments)]
fn good_features_to_track<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    img: &Bound<'py, PyAny>,
    max_corners: i64,
    quality_level: f64,
    min_distance: f64,
    block_size: u32,
    use_harris_detector: bool,
    k: f64,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let measure = if use_harris_detector {
        Measure::harris(finite("k", k)?).map_err(to_py_err)?
    } else {
        Measure::MinEigen
    };
    let p = CornerParams {
        block: block_size,
        measure,
    };
    let sel = SelectParams {
        max_corners: usize::try_from(max_corners.max(0)).unwrap_or(0),
        quality: finite("quality_level", quality_level)?,
        min_distance: finite("min_distance", min_distance)?,
    };
    let img = gray(img, "img")?;
    let c = &ctx.inner;
    let corners = py
        .detach(|| vehicle_vision::corners::good_features(c, &img, &p, &sel))
        .map_err(to_py_err)?;
    let rows: Vec<[f32; 2]> = corners.iter().map(|c| [c.x as f32, c.y as f32]).collect();
    Ok(rows3(py, &rows))
}

type FlowOut<'py> = (
    Bound<'py, PyArray3<f32>>,
    Bound<'py, PyArray2<u8>>,
    Bound<'py, PyArray2<f32>>,
);

/// Pyramidal Lucas-Kanade, as `cv2.calcOpticalFlowPyrLK(prev_img,
/// next_img, prev_pts, None, winSize=win_size, maxLevel=max_level, criteria=criteria,
/// minEigThreshold=min_eig_threshold)`. `prev_pts`: float32 N x 1 x 2 or N x 2; `criteria`:
/// (count, eps) or OpenCV's (type, count, eps). Returns (next_pts float32 N x 1 x 2, status
/// uint8 N x 1, err float32 N x 1). Fixed point inside: the median endpoint differs from
/// OpenCV's by <= 0.05 px on real pairs.
#[pyfunction]
#[pyo3(signature = (
    ctx, prev_img, next_img, prev_pts, win_size = None, max_level = 3, criteria = None,
    min_eig_threshold = 1e-4
))]
#[allow(clippy::too_many_arguments)]
fn calc_optical_flow_pyr_lk<'py>(
    py: Python<'py>,
    ctx: &PyContext,
    prev_img: &Bound<'py, PyAny>,
    next_img: &Bound<'py, PyAny>,
    prev_pts: &Bound<'py, PyAny>,
    win_size: Option<&Bound<'py, PyAny>>,
    max_level: u32,
    criteria: Option<&Bound<'py, PyTuple>>,
    min_eig_threshold: f64,
) -> PyResult<FlowOut<'py>> {
    let win = match win_size {
        Some(v) => {
            let (w, h) = pair_u32("win_size", v)?;
            if w != h {
                return Err(invalid(
                    "win_size",
                    format!("only square windows, got ({w}, {h})"),
                ));
            }
            w
        }
        None => 21,
    };
    let (iters, eps) = match criteria {
        None => (30.0, 0.01),
        Some(t) => {
            // (count, eps) or OpenCV's (type, count, eps).
            let v: Vec<f64> = t
                .extract()
                .map_err(|_| invalid("criteria", "expected (count, eps) or (type, count, eps)"))?;
            match v.as_slice() {
                [n, e] | [_, n, e] => (*n, *e),
                _ => return Err(invalid("criteria", "expected 2 or 3 numbers")),
            }
        }
    };
    if !(1.0..=100.0).contains(&iters) || iters.fract() != 0.0 {
        return Err(invalid(
            "criteria",
            format!("count {iters} is not an integer in 1..=100"),
        ));
    }
    let p = FlowParams {
        win,
        max_level,
        iters: iters as u32,
        eps: finite("criteria", eps)?,
        min_eig: finite("min_eig_threshold", min_eig_threshold)?,
    };
    let (pts, shape) = f32_values(prev_pts, "prev_pts", &[2, 3], "N x 2 or N x 1 x 2")?;
    if *shape.last().unwrap_or(&0) != 2 || (shape.len() == 3 && shape[1] != 1) {
        return Err(invalid(
            "prev_pts",
            format!("expected shape N x 2 or N x 1 x 2, got {shape:?}"),
        ));
    }
    let pts: Vec<[f32; 2]> = pts.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let a = gray(prev_img, "prev_img")?;
    let b = gray(next_img, "next_img")?;
    let c = &ctx.inner;
    let res = py
        .detach(|| vehicle_vision::flow::track(c, &a, &b, &pts, &p))
        .map_err(to_py_err)?;
    let next: Vec<[f32; 2]> = res.tracks.iter().map(|t| [t.x2, t.y2]).collect();
    let n = res.tracks.len();
    let status: Vec<u8> = res.tracks.iter().map(|t| t.status as u8).collect();
    let err: Vec<f32> = res.tracks.iter().map(|t| t.error).collect();
    Ok((
        rows3(py, &next),
        vec2(py, n, 1, status),
        vec2(py, n, 1, err),
    ))
}

/// Seconds per call of the Rust function behind `op` (`"erode"`: 3 x 3 rect, one iteration;
/// `"gaussian_blur"`: 5 x 5), timed inside Rust over `calls` calls on the image already
/// converted: the baseline of the Python call-overhead benchmark
/// (`python/benchmarks/overhead.py`).
#[pyfunction]
#[pyo3(signature = (ctx, op, img, calls))]
fn time_rust_call(
    py: Python<'_>,
    ctx: &PyContext,
    op: &str,
    img: &Bound<'_, PyAny>,
    calls: u32,
) -> PyResult<f64> {
    let img = gray(img, "img")?;
    if calls == 0 {
        return Err(invalid("calls", "must be at least 1"));
    }
    let c = &ctx.inner;
    let one: Box<dyn Fn() -> vehicle_vision::Result<Image<u8>> + Send + Sync> = match op {
        "erode" => Box::new(|| {
            vehicle_vision::morphology::erode(c, &img, StructuringElement::rect(3, 3), 1)
        }),
        "gaussian_blur" => Box::new(|| vehicle_vision::filter::gaussian_blur(c, &img, 5, 0.0)),
        other => {
            return Err(invalid(
                "op",
                format!("{other:?} is not \"erode\" or \"gaussian_blur\""),
            ))
        }
    };
    py.detach(|| {
        one()?;
        let t = std::time::Instant::now();
        for _ in 0..calls {
            std::hint::black_box(one()?);
        }
        Ok(t.elapsed().as_secs_f64() / calls as f64)
    })
    .map_err(to_py_err)
}

/// Adds the kernel functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(erode, m)?)?;
    m.add_function(wrap_pyfunction!(dilate, m)?)?;
    m.add_function(wrap_pyfunction!(morphology_ex, m)?)?;
    m.add_function(wrap_pyfunction!(gaussian_blur, m)?)?;
    m.add_function(wrap_pyfunction!(sobel, m)?)?;
    m.add_function(wrap_pyfunction!(pyr_down, m)?)?;
    m.add_function(wrap_pyfunction!(canny, m)?)?;
    m.add_function(wrap_pyfunction!(cvt_color, m)?)?;
    m.add_function(wrap_pyfunction!(in_range, m)?)?;
    m.add_function(wrap_pyfunction!(remap, m)?)?;
    m.add_function(wrap_pyfunction!(hough_lines, m)?)?;
    m.add_function(wrap_pyfunction!(hough_segments, m)?)?;
    m.add_function(wrap_pyfunction!(stereo_bm, m)?)?;
    m.add_function(wrap_pyfunction!(match_template, m)?)?;
    m.add_function(wrap_pyfunction!(distance_transform, m)?)?;
    m.add_function(wrap_pyfunction!(good_features_to_track, m)?)?;
    m.add_function(wrap_pyfunction!(calc_optical_flow_pyr_lk, m)?)?;
    m.add_function(wrap_pyfunction!(time_rust_call, m)?)?;
    Ok(())
}
