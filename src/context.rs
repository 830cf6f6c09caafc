//! Choosing and opening a backend: [`Context`], [`Backend`], [`AdapterInfo`].

use crate::{Error, Result};
use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;
use std::sync::{Arc, Mutex, Once};

/// Which implementation runs the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Backend {
    /// The best available: a hardware GPU (Vulkan, Metal or DX12 before GL), else the CPU
    /// reference. Software rasterisers (lavapipe, llvmpipe, WARP, SwiftShader) are slower
    /// than the CPU reference and are taken only when named or with
    /// `VV_ALLOW_SOFTWARE_GPU=1` (see [`auto_choice`]). Honours `WGPU_BACKEND` and
    /// `WGPU_ADAPTER_NAME`.
    Auto,
    /// Vulkan only.
    Vulkan,
    /// OpenGL / GLES (EGL where headless) only.
    Gl,
    /// Metal only.
    Metal,
    /// Direct3D 12 only.
    Dx12,
    /// The CPU reference (`vehicle-vision-cpu`), no GPU involved.
    Cpu,
}

impl Backend {
    fn wgpu_backends(self) -> wgpu::Backends {
        match self {
            Backend::Auto => wgpu::Backends::from_env().unwrap_or(
                wgpu::Backends::VULKAN
                    | wgpu::Backends::GL
                    | wgpu::Backends::METAL
                    | wgpu::Backends::DX12,
            ),
            Backend::Vulkan => wgpu::Backends::VULKAN,
            Backend::Gl => wgpu::Backends::GL,
            Backend::Metal => wgpu::Backends::METAL,
            Backend::Dx12 => wgpu::Backends::DX12,
            Backend::Cpu => wgpu::Backends::empty(),
        }
    }

    fn from_wgpu(b: wgpu::Backend) -> Backend {
        match b {
            wgpu::Backend::Vulkan => Backend::Vulkan,
            wgpu::Backend::Gl => Backend::Gl,
            wgpu::Backend::Metal => Backend::Metal,
            wgpu::Backend::Dx12 => Backend::Dx12,
            _ => Backend::Auto,
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Backend::Auto => "auto",
            Backend::Vulkan => "vulkan",
            Backend::Gl => "gl",
            Backend::Metal => "metal",
            Backend::Dx12 => "dx12",
            Backend::Cpu => "cpu",
        })
    }
}

impl FromStr for Backend {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "auto" => Backend::Auto,
            "vulkan" | "vk" => Backend::Vulkan,
            "gl" | "gles" | "opengl" => Backend::Gl,
            "metal" | "mtl" => Backend::Metal,
            "dx12" | "d3d12" => Backend::Dx12,
            "cpu" => Backend::Cpu,
            other => {
                return Err(Error::invalid(
                    "backend",
                    format!("`{other}` is not one of auto, vulkan, gl, metal, dx12, cpu"),
                ))
            }
        })
    }
}

/// What kind of device an adapter is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceKind {
    /// A discrete GPU.
    DiscreteGpu,
    /// A GPU sharing memory with the CPU.
    IntegratedGpu,
    /// A virtualised GPU.
    VirtualGpu,
    /// A software rasteriser exposed as a GPU (lavapipe, llvmpipe, WARP, SwiftShader).
    SoftwareGpu,
    /// An adapter that does not say.
    Other,
    /// vehicle-vision's own CPU reference.
    CpuReference,
}

/// What runs the kernels of a [`Context`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterInfo {
    /// Adapter name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// The backend it runs on ([`Backend::Cpu`] for the CPU reference).
    pub backend: Backend,
    /// Hardware, software or the CPU reference.
    pub kind: DeviceKind,
    /// Driver name, where the backend reports one.
    pub driver: String,
    /// Driver version or details, where reported.
    pub driver_info: String,
}

impl AdapterInfo {
    fn cpu_reference() -> Self {
        AdapterInfo {
            name: "vehicle-vision CPU reference".into(),
            backend: Backend::Cpu,
            kind: DeviceKind::CpuReference,
            driver: "vehicle-vision-cpu".into(),
            driver_info: env!("CARGO_PKG_VERSION").into(),
        }
    }

    fn from_wgpu(i: &wgpu::AdapterInfo) -> Self {
        AdapterInfo {
            name: i.name.clone(),
            backend: Backend::from_wgpu(i.backend),
            kind: match i.device_type {
                wgpu::DeviceType::DiscreteGpu => DeviceKind::DiscreteGpu,
                wgpu::DeviceType::IntegratedGpu => DeviceKind::IntegratedGpu,
                wgpu::DeviceType::VirtualGpu => DeviceKind::VirtualGpu,
                wgpu::DeviceType::Cpu => DeviceKind::SoftwareGpu,
                wgpu::DeviceType::Other => DeviceKind::Other,
            },
            driver: i.driver.clone(),
            driver_info: i.driver_info.clone(),
        }
    }

    /// Rank for [`Backend::Auto`]: lower is preferred.
    fn rank(&self) -> u32 {
        let hw = match self.kind {
            DeviceKind::DiscreteGpu => 0,
            DeviceKind::IntegratedGpu => 1,
            DeviceKind::VirtualGpu => 2,
            DeviceKind::Other => 3,
            DeviceKind::SoftwareGpu => 4,
            DeviceKind::CpuReference => 9,
        };
        let gl = u32::from(self.backend == Backend::Gl);
        // Hardware on any backend first (GL last among equals); software Vulkan before GL.
        if hw < 4 {
            hw * 2 + gl
        } else {
            10 + gl * 2
        }
    }
}

impl fmt::Display for AdapterInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} [{}, {:?}", self.name, self.backend, self.kind)?;
        if !self.driver.is_empty() {
            write!(f, ", {}", self.driver)?;
            if !self.driver_info.is_empty() {
                write!(f, " {}", self.driver_info)?;
            }
        }
        write!(f, "]")
    }
}

/// A compiled entry point and its bind group layout.
pub(crate) type CompiledKernel = (wgpu::ComputePipeline, wgpu::BindGroupLayout);

/// An opened GPU: device, queue and the compiled-pipeline cache.
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub limits: wgpu::Limits,
    pub lost: Arc<Mutex<Option<String>>>,
    /// The first wgpu error no error scope caught (taken by the next check).
    pub uncaptured: Arc<Mutex<Option<String>>>,
    /// Compiled pipelines and their bind group layouts, by `(family, entry)`.
    pub pipelines: Mutex<HashMap<(&'static str, &'static str), CompiledKernel>>,
    pub modules: Mutex<HashMap<&'static str, wgpu::ShaderModule>>,
    /// Free image buffers for reuse (see `buffers::BufferPool`).
    pub pool: Arc<crate::buffers::BufferPool>,
    /// Constant host-built tables (HSV divisors, trig tables, ...), uploaded once.
    pub tables: Mutex<HashMap<&'static str, wgpu::Buffer>>,
    /// On GL (whose buffer creation in wgpu does not check for `GL_OUT_OF_MEMORY`, see
    /// [`Gpu::gl_out_of_memory`]), the lock that serialises this context's calls into wgpu (see
    /// [`Gpu::gl_serial`]); `None` elsewhere.
    pub gl_lock: Option<GlSerial>,
}

/// The lock of [`Gpu::gl_serial`], shared with the buffer pool and the buffers that destroy
/// themselves.
pub(crate) type GlSerial = Arc<parking_lot::ReentrantMutex<()>>;

/// Holds `lock` (if any) while a GL call runs.
pub(crate) fn gl_serial(
    lock: &Option<GlSerial>,
) -> Option<parking_lot::ReentrantMutexGuard<'_, ()>> {
    lock.as_ref().map(|l| l.lock())
}

/// A wgpu buffer that, on GL, is destroyed under the context's [`GlSerial`] lock.
pub(crate) struct SerialBuffer {
    buf: std::mem::ManuallyDrop<wgpu::Buffer>,
    lock: Option<GlSerial>,
}

impl SerialBuffer {
    pub(crate) fn new(buf: wgpu::Buffer, lock: &Option<GlSerial>) -> Self {
        SerialBuffer {
            buf: std::mem::ManuallyDrop::new(buf),
            lock: lock.clone(),
        }
    }
}

impl std::ops::Deref for SerialBuffer {
    type Target = wgpu::Buffer;
    fn deref(&self) -> &wgpu::Buffer {
        &self.buf
    }
}

impl Drop for SerialBuffer {
    fn drop(&mut self) {
        let _g = gl_serial(&self.lock);
        // SAFETY: dropped once, here; the field is not used after.
        unsafe { std::mem::ManuallyDrop::drop(&mut self.buf) };
    }
}

impl Gpu {
    /// On GL, holds this context's lock while the caller is inside wgpu; `None` elsewhere.
    ///
    /// wgpu's GL backend makes its GL context current under a lock that panics after 6 s of
    /// waiting ("Could not lock adapter context"), and on llvmpipe a submission runs its
    /// kernels inside that lock, as does a wait for the device: a second thread that touched
    /// the device during a long submission (in CI: a GTSDB frame on GL beside other tests on
    /// the same context) panicked. Every call of this crate into a GL device (buffers made,
    /// written, mapped and destroyed, pipelines compiled, submissions, waits) takes this lock
    /// first, which waits without a limit, so wgpu's own lock is never contended. It is
    /// re-entrant, and taken before any other lock of the context.
    pub fn gl_serial(&self) -> Option<parking_lot::ReentrantMutexGuard<'_, ()>> {
        gl_serial(&self.gl_lock)
    }

    /// A host-readable buffer of `bytes` that copies land in; out of memory is
    /// [`Error::OutOfMemory`] naming `what`.
    pub fn staging(&self, what: &str, bytes: u64) -> Result<SerialBuffer> {
        let usage = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let buf = self.new_buffer(what, bytes, usage)?;
        Ok(SerialBuffer::new(buf, &self.gl_lock))
    }

    /// A new buffer of `bytes` (unmapped) under the GL lock; a failed allocation is
    /// [`Error::OutOfMemory`] naming `what`, on every backend (GL's flag read as well).
    pub fn new_buffer(
        &self,
        what: &str,
        bytes: u64,
        usage: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer> {
        let _g = self.gl_serial();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(what),
            size: bytes,
            usage,
            mapped_at_creation: false,
        });
        let failed = pollster::block_on(scope.pop()).map(|e| e.to_string());
        if let Some(e) =
            failed.or_else(|| self.gl_out_of_memory().then(|| "GL_OUT_OF_MEMORY".into()))
        {
            return Err(Error::OutOfMemory(format!("{what} ({bytes} bytes): {e}")));
        }
        Ok(buf)
    }

    /// On GL: whether the driver raised `GL_OUT_OF_MEMORY` since the last check (the error
    /// flags are read, and so cleared). wgpu's GL backend creates buffers without reading
    /// them, so a buffer the driver could not allocate would come back with no storage and
    /// the kernels writing it would give wrong results in silence; the allocations and the
    /// submissions check here instead. Always false on other backends.
    pub fn gl_out_of_memory(&self) -> bool {
        if self.gl_lock.is_none() {
            return false;
        }
        #[cfg(any(windows, all(unix, not(target_vendor = "apple"))))]
        {
            use glow::HasContext;
            // SAFETY: only the GL error flags are read, under wgpu's own context lock (which
            // makes the context current on this thread); no wgpu object is touched.
            let Some(dev) = (unsafe { self.device.as_hal::<wgpu::hal::api::Gles>() }) else {
                return false;
            };
            let gl = dev.context().lock();
            let mut oom = false;
            // Each call returns and clears one flag; a context has at most a few.
            for _ in 0..16 {
                match unsafe { gl.get_error() } {
                    glow::NO_ERROR => break,
                    glow::OUT_OF_MEMORY => oom = true,
                    _ => {}
                }
            }
            oom
        }
        #[cfg(not(any(windows, all(unix, not(target_vendor = "apple")))))]
        false
    }
}

impl Gpu {
    /// The device copy of the constant table `name`, made from `words()` on first use.
    pub fn table(&self, name: &'static str, words: impl FnOnce() -> Vec<u32>) -> wgpu::Buffer {
        let _g = self.gl_serial();
        let mut tables = self.tables.lock().unwrap_or_else(|e| e.into_inner());
        tables
            .entry(name)
            .or_insert_with(|| {
                use wgpu::util::DeviceExt;
                self.device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(name),
                        contents: bytemuck::cast_slice(&words()),
                        usage: wgpu::BufferUsages::STORAGE,
                    })
            })
            .clone()
    }
}

impl Gpu {
    /// Fails with [`Error::DeviceLost`] once the device has been lost, and with
    /// [`Error::Shader`] for an error that escaped the error scopes since the last check.
    pub fn check_lost(&self) -> Result<()> {
        if let Some(reason) = &*self.lost.lock().unwrap_or_else(|e| e.into_inner()) {
            return Err(Error::DeviceLost(reason.clone()));
        }
        if let Some(e) = self
            .uncaptured
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            return Err(
                if e.contains("Out of Memory") || e.contains("OutOfMemory") {
                    Error::OutOfMemory(e)
                } else {
                    Error::Shader(e)
                },
            );
        }
        Ok(())
    }
}

pub(crate) enum Inner {
    Gpu(Arc<Gpu>),
    Cpu,
}

/// The most host threads a context may start ([`Context::with_threads`]): far above any
/// machine's cores, and low enough that starting them takes milliseconds (65,536 threads
/// took more than 30 s to start, for no gain).
pub const MAX_THREADS: usize = 1024;

/// The host threads of a context: rayon's global pool (one thread a core) or a pool of its
/// own with a chosen count.
#[derive(Clone)]
pub(crate) enum Threads {
    Global,
    /// One thread: the calling one, no pool (`vehicle_vision_cpu::par::sequential`).
    One,
    Own(Arc<rayon::ThreadPool>),
}

impl Threads {
    fn new(threads: Option<usize>) -> Result<Threads> {
        let Some(n) = threads else {
            return Ok(Threads::Global);
        };
        if n == 0 {
            return Err(Error::invalid("threads", "0 threads: give at least 1"));
        }
        if n > MAX_THREADS {
            return Err(Error::invalid(
                "threads",
                format!("{n} threads: at most {MAX_THREADS}"),
            ));
        }
        if n == 1 {
            return Ok(Threads::One);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("vehicle-vision-{i}"))
            .build()
            .map(|p| Threads::Own(Arc::new(p)))
            .map_err(|e| Error::invalid("threads", format!("cannot start {n} threads: {e}")))
    }
}

/// Live objects on a context's device, as [`Context::device_objects`] reads them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeviceObjects {
    /// Buffers alive on the device: images, tables, staging, pooled ones included.
    pub buffers: u64,
    /// Device memory bound to those buffers, bytes (0 where the backend does not count it,
    /// as GL does not).
    pub buffer_bytes: u64,
    /// Bind groups alive (0 where the backend does not count them, as GL does not).
    pub bind_groups: u64,
    /// Command encoders alive (0 where the backend does not count them).
    pub command_encoders: u64,
    /// Bytes of free image buffers kept for reuse ([`Context::pooled_bytes`]).
    pub pooled_bytes: u64,
    /// How many free image buffers are kept for reuse (counted in `buffers`).
    pub pooled_buffers: u64,
}

/// The entry point: an opened backend on which every kernel runs.
///
/// A context is cheap to share (`&Context` across threads); pipelines are compiled once, on
/// first use, and cached. On [`Backend::Cpu`] the same API runs the CPU reference.
pub struct Context {
    pub(crate) inner: Inner,
    info: AdapterInfo,
    threads: Threads,
}

impl fmt::Debug for Context {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Context({})", self.info)
    }
}

static CHOICE_LOGGED: Once = Once::new();

/// The environment variable that lets [`Backend::Auto`] take a software rasteriser
/// (lavapipe, llvmpipe, WARP, SwiftShader): `VV_ALLOW_SOFTWARE_GPU=1`.
pub const ALLOW_SOFTWARE_GPU: &str = "VV_ALLOW_SOFTWARE_GPU";

/// Whether `VV_ALLOW_SOFTWARE_GPU` is set to a true value (`1`, `true`, `yes`).
pub fn software_gpu_allowed() -> bool {
    std::env::var(ALLOW_SOFTWARE_GPU)
        .map(|v| matches!(v.trim().to_lowercase().as_str(), "1" | "true" | "yes"))
        .unwrap_or(false)
}

/// Whether [`Backend::Auto`] may take this adapter: a hardware (or unnamed-kind) GPU, or a
/// software rasteriser when `allow_software`; never the CPU reference entry of
/// [`Context::adapters`].
///
/// Software rasterisers run the kernels on the host's cores through a GPU driver: measured
/// on 2 cores, lavapipe is 10-50x slower than the CPU reference on every family (Canny at
/// 640x480 14 ms against 1.3 ms, StereoBM 320 ms against 23 ms), so Auto skips them unless
/// named (`Backend::Vulkan`, `Backend::Gl`) or allowed.
pub fn auto_accepts(adapter: &AdapterInfo, allow_software: bool) -> bool {
    match adapter.kind {
        DeviceKind::CpuReference => false,
        DeviceKind::SoftwareGpu => allow_software,
        _ => true,
    }
}

/// The adapter [`Backend::Auto`] takes from a list ranked best first (as
/// [`Context::adapters`] gives it): the first that [`auto_accepts`]; `None` means the CPU
/// reference.
pub fn auto_choice(ranked: &[AdapterInfo], allow_software: bool) -> Option<usize> {
    ranked.iter().position(|a| auto_accepts(a, allow_software))
}

static RUNTIME_DIR: Once = Once::new();

/// Mesa's drivers print `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
/// (twice, on every run) when the variable is unset or names no directory, as under cron,
/// `sudo` and in containers; they only need some private directory. Before the first
/// instance, point it at a private one (mode 0700) in the temporary folder.
fn ensure_runtime_dir() {
    RUNTIME_DIR.call_once(|| {
        let ok = std::env::var_os("XDG_RUNTIME_DIR")
            .map(std::path::PathBuf::from)
            .is_some_and(|p| p.is_dir());
        if ok {
            return;
        }
        // One directory a user, reused across runs; one a process if that one is not ours.
        let user = std::env::var("USER")
            .or_else(|_| std::env::var("LOGNAME"))
            .unwrap_or_else(|_| "user".into());
        let tmp = std::env::temp_dir();
        let shared = tmp.join(format!("vehicle-vision-runtime-{user}"));
        let own = tmp.join(format!("vehicle-vision-runtime-{}", std::process::id()));
        for dir in [shared, own] {
            if std::fs::create_dir_all(&dir).is_err() {
                continue;
            }
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let private = std::fs::Permissions::from_mode(0o700);
                if std::fs::set_permissions(&dir, private).is_err() {
                    continue;
                }
            }
            // Set once, before any instance (and so before any driver thread) exists.
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
            return;
        }
    });
}

fn instance(backends: wgpu::Backends) -> wgpu::Instance {
    ensure_runtime_dir();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    desc.flags = wgpu::InstanceFlags::empty().with_env();
    wgpu::Instance::new(desc)
}

fn candidates(backend: Backend) -> Vec<wgpu::Adapter> {
    let backends = backend.wgpu_backends();
    if backends.is_empty() {
        return Vec::new();
    }
    let adapters = pollster::block_on(instance(backends).enumerate_adapters(backends));
    let name_filter = std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .map(|s| s.to_lowercase())
        .filter(|s| !s.is_empty());
    let mut out: Vec<wgpu::Adapter> = adapters
        .into_iter()
        .filter(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        })
        .filter(|a| match &name_filter {
            Some(f) => a.get_info().name.to_lowercase().contains(f),
            None => true,
        })
        .collect();
    out.sort_by_key(|a| AdapterInfo::from_wgpu(&a.get_info()).rank());
    out
}

impl Context {
    /// Opens `backend`. [`Backend::Auto`] never fails: it takes the best hardware GPU
    /// adapter, else the CPU reference, and logs its choice and the reason once (target
    /// `vehicle_vision`); software rasterisers only with `VV_ALLOW_SOFTWARE_GPU=1` (see
    /// [`auto_accepts`]). An explicit GPU backend takes its best adapter, software or not,
    /// and without a usable one is [`Error::NoAdapter`].
    ///
    /// Host work (the CPU reference's kernels, and the pipelines' host stages) runs on all
    /// cores; [`Context::with_threads`] chooses the count.
    pub fn new(backend: Backend) -> Result<Context> {
        Self::open_with(backend, Threads::Global)
    }

    /// [`Context::new`] with `threads` host threads for the CPU reference's kernels and the
    /// pipelines' host stages, instead of one a core. Results do not depend on the count (see
    /// `vehicle_vision_cpu::par`). Errors: `threads` is 0 or above [`MAX_THREADS`], or the threads cannot start.
    ///
    /// ```
    /// use vehicle_vision::{filter, Backend, Context, Image};
    /// let one = Context::with_threads(Backend::Cpu, 1)?;
    /// let seven = Context::with_threads(Backend::Cpu, 7)?;
    /// assert_eq!(seven.threads(), 7);
    /// let img = Image::<u8>::from_fn(96, 64, |x, y| (x * 7 ^ y * 3) as u8)?;
    /// assert_eq!(
    ///     filter::gaussian_blur(&one, &img, 5, 0.0)?,
    ///     filter::gaussian_blur(&seven, &img, 5, 0.0)?
    /// );
    /// assert!(Context::with_threads(Backend::Cpu, 0).is_err());
    /// assert!(Context::with_threads(Backend::Cpu, 1_000_000).is_err());
    /// # Ok::<(), vehicle_vision::Error>(())
    /// ```
    pub fn with_threads(backend: Backend, threads: usize) -> Result<Context> {
        Self::open_with(backend, Threads::new(Some(threads))?)
    }

    fn open_with(backend: Backend, threads: Threads) -> Result<Context> {
        if backend == Backend::Cpu {
            return Ok(Context::cpu_on(threads));
        }
        let mut reasons = Vec::new();
        let allow_software = software_gpu_allowed();
        let mut skipped = Vec::new();
        for adapter in candidates(backend) {
            let info = AdapterInfo::from_wgpu(&adapter.get_info());
            if backend == Backend::Auto && !auto_accepts(&info, allow_software) {
                skipped.push(format!("{} ({})", info.name, info.backend));
                continue;
            }
            match Self::open(&adapter, threads.clone()) {
                Ok(ctx) => {
                    if backend == Backend::Auto {
                        CHOICE_LOGGED.call_once(|| {
                            log::info!("vehicle-vision: running on {}", ctx.info);
                        });
                    }
                    return Ok(ctx);
                }
                Err(e) => reasons.push(format!("{}: {e}", adapter.get_info().name)),
            }
        }
        if backend == Backend::Auto {
            CHOICE_LOGGED.call_once(|| {
                if skipped.is_empty() {
                    log::warn!(
                        "vehicle-vision: no GPU adapter found{}; running on the CPU reference",
                        if reasons.is_empty() {
                            String::new()
                        } else {
                            format!(" ({})", reasons.join("; "))
                        }
                    );
                } else {
                    log::info!(
                        "vehicle-vision: running on the CPU reference: no hardware GPU{}, and \
                         the software rasterisers ({}) are slower than it; name the backend \
                         or set {ALLOW_SOFTWARE_GPU}=1 to use them",
                        if reasons.is_empty() {
                            String::new()
                        } else {
                            format!(" could be opened ({})", reasons.join("; "))
                        },
                        skipped.join(", ")
                    );
                }
            });
            return Ok(Context::cpu_on(threads));
        }
        Err(Error::NoAdapter {
            backend: backend.to_string(),
            reason: if reasons.is_empty() {
                "no adapter with compute shaders was found (is the driver installed? for \
                 Vulkan on a machine without a GPU install Mesa's lavapipe: \
                 mesa-vulkan-drivers libvulkan1)"
                    .into()
            } else {
                reasons.join("; ")
            },
        })
    }

    /// A context on the CPU reference, on all cores.
    pub fn cpu() -> Context {
        Context::cpu_on(Threads::Global)
    }

    fn cpu_on(threads: Threads) -> Context {
        Context {
            inner: Inner::Cpu,
            info: AdapterInfo::cpu_reference(),
            threads,
        }
    }

    /// How many host threads run this context's host work (see [`Context::with_threads`]).
    pub fn threads(&self) -> usize {
        match &self.threads {
            Threads::Global => rayon::current_num_threads(),
            Threads::One => 1,
            Threads::Own(p) => p.current_num_threads(),
        }
    }

    /// Runs `f` on this context's host threads: CPU-reference calls made inside it (this
    /// crate's and `vehicle_vision_cpu`'s) use the context's thread count. Blocks until `f`
    /// returns.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.threads {
            Threads::Global => f(),
            Threads::One => vehicle_vision_cpu::par::sequential(f),
            Threads::Own(p) => p.install(f),
        }
    }

    fn open(adapter: &wgpu::Adapter, threads: Threads) -> Result<Context> {
        let info = AdapterInfo::from_wgpu(&adapter.get_info());
        let limits = adapter.limits();
        let desc = wgpu::DeviceDescriptor {
            label: Some("vehicle-vision"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&desc)).map_err(|e| Error::NoAdapter {
                backend: info.backend.to_string(),
                reason: format!("request_device failed: {e}"),
            })?;
        let gl_lock = (info.backend == Backend::Gl).then(GlSerial::default);
        let lost = Arc::new(Mutex::new(None));
        let lost_cb = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            *lost_cb.lock().unwrap_or_else(|e| e.into_inner()) = Some(format!("{reason:?}: {msg}"));
        });
        // wgpu's default handler panics; keep errors that escape our scopes for the next check.
        let uncaptured = Arc::new(Mutex::new(None));
        let unc = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            log::error!("vehicle-vision: uncaptured wgpu error: {e}");
            let mut slot = unc.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));
        Ok(Context {
            inner: Inner::Gpu(Arc::new(Gpu {
                device,
                queue,
                limits,
                lost,
                uncaptured,
                pipelines: Mutex::new(HashMap::new()),
                modules: Mutex::new(HashMap::new()),
                tables: Mutex::new(HashMap::new()),
                pool: Arc::new(crate::buffers::BufferPool::new(gl_lock.clone())),
                gl_lock,
            })),
            info,
            threads,
        })
    }

    /// What runs the kernels.
    pub fn adapter_info(&self) -> &AdapterInfo {
        &self.info
    }

    /// The backend in use ([`Backend::Cpu`] for the CPU reference).
    pub fn backend(&self) -> Backend {
        self.info.backend
    }

    /// True when kernels run on a GPU adapter (hardware or software), false on the CPU reference.
    pub fn is_gpu(&self) -> bool {
        matches!(self.inner, Inner::Gpu(_))
    }

    /// The largest storage buffer a kernel may bind, in bytes (`u64::MAX` on the CPU reference).
    pub fn max_buffer_bytes(&self) -> u64 {
        match &self.inner {
            Inner::Gpu(g) => g
                .limits
                .max_storage_buffer_binding_size
                .min(g.limits.max_buffer_size),
            Inner::Cpu => u64::MAX,
        }
    }

    /// Bytes of free GPU image buffers this context keeps for reuse: an image's buffer goes
    /// back to the context when the last [`crate::DeviceImage`] holding it is dropped, and a
    /// later image of the same size takes it (at most 256 MiB are kept, the least recently
    /// returned destroyed first; 0 on the CPU reference).
    pub fn pooled_bytes(&self) -> u64 {
        self.gpu().map_or(0, |g| g.pool.free_bytes())
    }

    /// What this context holds on its device now (wgpu-hal's live-object counters): what a
    /// long run samples to show that nothing leaks. All zero on the CPU reference.
    pub fn device_objects(&self) -> DeviceObjects {
        let Some(g) = self.gpu() else {
            return DeviceObjects::default();
        };
        let c = g.device.get_internal_counters();
        let n = |v: isize| v.max(0) as u64;
        DeviceObjects {
            buffers: n(c.hal.buffers.read()),
            buffer_bytes: n(c.hal.buffer_memory.read()),
            bind_groups: n(c.hal.bind_groups.read()),
            command_encoders: n(c.hal.command_encoders.read()),
            pooled_bytes: g.pool.free_bytes(),
            pooled_buffers: g.pool.free_buffers(),
        }
    }

    /// Every adapter with compute shaders on `backend` ([`Backend::Auto`]: all), best first
    /// as `Auto` ranks them, then the CPU reference.
    pub fn adapters(backend: Backend) -> Vec<AdapterInfo> {
        let mut v: Vec<AdapterInfo> = candidates(backend)
            .iter()
            .map(|a| AdapterInfo::from_wgpu(&a.get_info()))
            .collect();
        v.push(AdapterInfo::cpu_reference());
        v
    }

    /// Blocks until all submitted GPU work has finished (no-op on the CPU reference).
    pub fn wait_idle(&self) -> Result<()> {
        if let Inner::Gpu(g) = &self.inner {
            let _g = g.gl_serial();
            g.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::DeviceLost(format!("waiting for the GPU: {e}")))?;
            g.check_lost()?;
        }
        Ok(())
    }

    /// Destroys the GPU device now, as a driver reset would: every later call on this context
    /// fails with [`Error::DeviceLost`]. Does nothing on the CPU reference.
    pub fn destroy_device(&self) {
        if let Inner::Gpu(g) = &self.inner {
            g.device.destroy();
            let mut lost = g.lost.lock().unwrap_or_else(|e| e.into_inner());
            lost.get_or_insert_with(|| "destroyed by destroy_device".into());
        }
    }

    pub(crate) fn gpu(&self) -> Option<&Arc<Gpu>> {
        match &self.inner {
            Inner::Gpu(g) => Some(g),
            Inner::Cpu => None,
        }
    }
}
