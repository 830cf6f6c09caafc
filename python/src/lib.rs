//! The native module (`vehicle_vision._native`) of the `vehicle_vision` Python package:
//! numpy arrays in, numpy arrays out, over the `vehicle-vision` crate.
//!
//! Every function copies its input arrays into the crate's images (so the caller's arrays are
//! never written, and non-contiguous arrays are accepted), releases the GIL while the kernels
//! run, and turns the crate's typed errors into Python exceptions carrying their message
//! (see [`arrays::to_py_err`]). The Python-facing documentation lives in the `.pyi` stubs
//! beside the package.

use std::sync::Arc;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use vehicle_vision::{Backend, Context};

mod arrays;
mod kernels;
mod pipelines;

use arrays::to_py_err;

/// A compute context: a GPU device, or the CPU reference.
#[pyclass(name = "Context", module = "vehicle_vision", frozen)]
pub struct PyContext {
    pub(crate) inner: Arc<Context>,
}

fn backend_of(name: &str) -> PyResult<Backend> {
    Ok(match name {
        "auto" => Backend::Auto,
        "vulkan" => Backend::Vulkan,
        "gl" => Backend::Gl,
        "metal" => Backend::Metal,
        "dx12" => Backend::Dx12,
        "cpu" => Backend::Cpu,
        other => {
            return Err(PyValueError::new_err(format!(
                "invalid argument `backend`: {other:?} is not one of \"auto\", \"vulkan\", \
                 \"gl\", \"metal\", \"dx12\", \"cpu\""
            )))
        }
    })
}

#[pymethods]
impl PyContext {
    #[new]
    #[pyo3(signature = (backend = "auto", threads = None))]
    fn new(py: Python<'_>, backend: &str, threads: Option<usize>) -> PyResult<Self> {
        let b = backend_of(backend)?;
        if threads == Some(0) {
            return Err(PyValueError::new_err(
                "invalid argument `threads`: must be at least 1",
            ));
        }
        let ctx = py
            .detach(|| match threads {
                Some(t) => Context::with_threads(b, t),
                None => Context::new(b),
            })
            .map_err(to_py_err)?;
        Ok(PyContext {
            inner: Arc::new(ctx),
        })
    }

    /// The adapter, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) [Vulkan, Software, ...]`.
    #[getter]
    fn adapter(&self) -> String {
        self.inner.adapter_info().to_string()
    }

    /// `"vulkan"`, `"gl"`, `"metal"`, `"dx12"` or `"cpu"`.
    #[getter]
    fn backend(&self) -> String {
        self.inner.backend().to_string()
    }

    /// True on a GPU device (hardware or software), false on the CPU reference.
    #[getter]
    fn is_gpu(&self) -> bool {
        self.inner.is_gpu()
    }

    /// Worker threads of the CPU reference.
    #[getter]
    fn threads(&self) -> usize {
        self.inner.threads()
    }

    fn __repr__(&self) -> String {
        format!("Context({:?})", self.adapter())
    }
}

/// Decodes a PNG, JPEG or PNM file's bytes with the decoder the `vv` command line uses (the
/// `image` crate, with its default memory limits): `mode="rgb"` gives uint8 H x W x 3,
/// `mode="gray"` the grey image `vv` computes from it (`cv2.COLOR_RGB2GRAY`). Raises
/// `OSError` on data that is not such an image.
#[pyfunction]
#[pyo3(signature = (data, mode = "rgb"))]
fn decode_image<'py>(py: Python<'py>, data: &[u8], mode: &str) -> PyResult<Bound<'py, PyAny>> {
    if mode != "rgb" && mode != "gray" {
        return Err(arrays::invalid(
            "mode",
            format!("{mode:?} is not \"rgb\" or \"gray\""),
        ));
    }
    let rgb = py
        .detach(|| {
            let img = image::load_from_memory(data)
                .map_err(|e| vehicle_vision::Error::Io(format!("decode_image: {e}")))?;
            Ok::<_, vehicle_vision::Error>(vehicle_vision::Image::from(&img.to_rgb8()))
        })
        .map_err(to_py_err)?;
    if mode == "rgb" {
        return Ok(arrays::out3(py, rgb).into_any());
    }
    let g = vehicle_vision::cpu::color::to_gray(&rgb).map_err(to_py_err)?;
    Ok(arrays::out2(py, g).into_any())
}

/// Writes a uint8 grey (H x W) or RGB (H x W x 3) array as an image file; the format follows
/// the extension (PNG recommended), with the encoder `vv` uses.
#[pyfunction]
fn save_image(py: Python<'_>, path: std::path::PathBuf, img: &Bound<'_, PyAny>) -> PyResult<()> {
    match arrays::gray_or_rgb(img, "img")? {
        arrays::AnyU8::Gray(g) => py.detach(|| g.save(&path)),
        arrays::AnyU8::Rgb(c) => py.detach(|| c.save(&path)),
    }
    .map_err(to_py_err)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyContext>()?;
    m.add_function(wrap_pyfunction!(decode_image, m)?)?;
    m.add_function(wrap_pyfunction!(save_image, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    kernels::register(m)?;
    pipelines::register(m)?;
    Ok(())
}
