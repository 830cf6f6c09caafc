//! numpy arrays to and from the crate's images, and the crate's errors as Python exceptions.

use numpy::ndarray::{Array2, Array3};
use numpy::{
    Element, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyMemoryError, PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use vehicle_vision::{Error, Image, Pixel, MAX_SIDE};

/// The exception of a crate error: bad arguments raise `ValueError`, device memory
/// exhaustion `MemoryError`, file errors `OSError`, the rest (no adapter, device lost,
/// shader errors) `RuntimeError`; the message is the crate's, naming the argument.
pub fn to_py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidInput { .. } | Error::TooLarge { .. } => PyValueError::new_err(msg),
        Error::OutOfMemory(_) => PyMemoryError::new_err(msg),
        Error::Io(_) => PyOSError::new_err(msg),
        Error::NoAdapter { .. } | Error::DeviceLost(_) | Error::Shader(_) => {
            PyRuntimeError::new_err(msg)
        }
    }
}

/// A `ValueError` naming the argument, in the crate's words.
pub fn invalid(arg: &str, reason: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("invalid argument `{arg}`: {reason}"))
}

/// The array `obj` as `T` elements with its shape, copied (in C order, whatever its strides)
/// after checking it is a non-empty numpy array of `T`'s dtype with `ndims` dimensions.
fn elements<T: Element + Copy>(
    obj: &Bound<'_, PyAny>,
    arg: &str,
    dtype: &str,
    ndims: &[usize],
    shape_text: &str,
) -> PyResult<(Vec<T>, Vec<usize>)> {
    let untyped = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "invalid argument `{arg}`: expected a numpy array ({dtype}, {shape_text}), got {}",
            obj.get_type()
                .name()
                .map_or_else(|_| "an object".into(), |n| n.to_string())
        ))
    })?;
    let shape = untyped.shape().to_vec();
    let found_dtype = untyped.dtype().to_string();
    let typed = obj.cast::<PyArrayDyn<T>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "invalid argument `{arg}`: expected dtype {dtype}, got {found_dtype} (convert with \
             .astype(np.{dtype}))"
        ))
    })?;
    if !ndims.contains(&shape.len()) {
        return Err(invalid(
            arg,
            format!("expected shape {shape_text}, got {shape:?}"),
        ));
    }
    if shape.contains(&0) {
        return Err(invalid(
            arg,
            format!("the array is empty (shape {shape:?})"),
        ));
    }
    let ro = typed
        .try_readonly()
        .map_err(|e| invalid(arg, format!("cannot be read: {e}")))?;
    // `as_slice` also accepts Fortran-ordered arrays (in memory order): only a C-contiguous
    // array is copied as one slice; anything else goes element by element in C order.
    let data = match ro.as_slice() {
        Ok(s) if untyped.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    Ok((data, shape))
}

fn side(arg: &str, what: &str, v: usize) -> PyResult<u32> {
    match u32::try_from(v) {
        Ok(s) if s <= MAX_SIDE => Ok(s),
        _ => Err(invalid(
            arg,
            format!("{what} {v} exceeds the limit of {MAX_SIDE} px"),
        )),
    }
}

/// An `H x W` array of `T` as an image (copied).
pub fn image2<T: Element + Pixel>(
    obj: &Bound<'_, PyAny>,
    arg: &str,
    dtype: &str,
) -> PyResult<Image<T>> {
    let (data, shape) = elements::<T>(obj, arg, dtype, &[2], "H x W")?;
    let (h, w) = (
        side(arg, "height", shape[0])?,
        side(arg, "width", shape[1])?,
    );
    Image::from_vec(w, h, data).map_err(to_py_err)
}

/// A `uint8` `H x W` (grey) array.
pub fn gray(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Image<u8>> {
    image2::<u8>(obj, arg, "uint8")
}

/// A `uint8` `H x W x 3` array (channels in the order given).
pub fn rgb(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Image<[u8; 3]>> {
    let (data, shape) = elements::<u8>(obj, arg, "uint8", &[3], "H x W x 3")?;
    if shape[2] != 3 {
        return Err(invalid(
            arg,
            format!("expected 3 channels (H x W x 3), got shape {shape:?}"),
        ));
    }
    let (h, w) = (
        side(arg, "height", shape[0])?,
        side(arg, "width", shape[1])?,
    );
    let px: Vec<[u8; 3]> = data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Image::from_vec(w, h, px).map_err(to_py_err)
}

/// A `uint8` image that is either grey (`H x W`) or three-channel (`H x W x 3`).
pub enum AnyU8 {
    /// `H x W`.
    Gray(Image<u8>),
    /// `H x W x 3`.
    Rgb(Image<[u8; 3]>),
}

/// A `uint8` array of either layout.
pub fn gray_or_rgb(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<AnyU8> {
    let ndim = obj.cast::<PyUntypedArray>().map(|a| a.ndim()).unwrap_or(2);
    if ndim == 3 {
        rgb(obj, arg).map(AnyU8::Rgb)
    } else {
        let (data, shape) = elements::<u8>(obj, arg, "uint8", &[2], "H x W or H x W x 3")?;
        let (h, w) = (
            side(arg, "height", shape[0])?,
            side(arg, "width", shape[1])?,
        );
        Image::from_vec(w, h, data)
            .map(AnyU8::Gray)
            .map_err(to_py_err)
    }
}

/// A float32 array of any shape, flattened (C order).
pub fn f32_values(
    obj: &Bound<'_, PyAny>,
    arg: &str,
    ndims: &[usize],
    shape_text: &str,
) -> PyResult<(Vec<f32>, Vec<usize>)> {
    elements::<f32>(obj, arg, "float32", ndims, shape_text)
}

/// An image as an `H x W` array.
pub fn out2<'py, T: Element + Pixel>(py: Python<'py>, img: Image<T>) -> Bound<'py, PyArray2<T>> {
    let (w, h) = img.dimensions();
    vec2(py, h as usize, w as usize, img.into_vec())
}

/// `rows x cols` values (row-major) as an array.
pub fn vec2<T: Element>(
    py: Python<'_>,
    rows: usize,
    cols: usize,
    data: Vec<T>,
) -> Bound<'_, PyArray2<T>> {
    let a = Array2::from_shape_vec((rows, cols), data).expect("rows x cols values");
    PyArray2::from_owned_array(py, a)
}

/// A three-channel image as an `H x W x 3` array.
pub fn out3<'py>(py: Python<'py>, img: Image<[u8; 3]>) -> Bound<'py, PyArray3<u8>> {
    let (w, h) = img.dimensions();
    let a = Array3::from_shape_vec((h as usize, w as usize, 3), img.into_vec().into_flattened())
        .expect("an image's buffer is width x height x 3");
    PyArray3::from_owned_array(py, a)
}

/// Rows of `N` values as an `N_rows x 1 x N` array (OpenCV's layout for lines, segments and
/// points).
pub fn rows3<'py, T: Element + Copy, const N: usize>(
    py: Python<'py>,
    rows: &[[T; N]],
) -> Bound<'py, PyArray3<T>> {
    let flat: Vec<T> = rows.iter().flatten().copied().collect();
    let a = Array3::from_shape_vec((rows.len(), 1, N), flat).expect("rows x 1 x N");
    PyArray3::from_owned_array(py, a)
}

/// A finite float parameter.
pub fn finite(arg: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(arg, format!("{v} is not a finite number")))
    }
}
