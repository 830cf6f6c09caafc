//! Images on the device, the [`Recorder`] that chains kernels into one submission, and
//! explicit [`Readback`].
//!
//! # GPU layout
//! A [`DeviceImage`] on a GPU is one storage buffer of 32-bit words. Each row starts on a
//! word and takes [`PixelFormat::stride_words`] words: `u8` pixels are packed 4 to a word,
//! 16-bit pixels 2, 32-bit pixels 1, little-endian (pixel `x` of row `y` is at bit
//! `(x % per_word) * bits` of word `y * stride + x / per_word`). Padding bits after the last
//! pixel of a row are undefined and never read as pixels.

use crate::context::Gpu;
use crate::dispatch::{Groups, Kernel};
use crate::{Context, Error, Image, Pixel, PixelFormat, Result};
use std::any::Any;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Poll, Waker};

enum Storage {
    Gpu(PooledBuffer),
    Cpu(Arc<dyn Any + Send + Sync>),
}

/// Image buffers no longer referenced, by exact size in bytes, for later images of the same
/// size (a stream's frames allocate the same images every batch). Owned by the context's
/// GPU; at most [`BufferPool::MAX_BYTES`] are kept, the least recently returned destroyed
/// first, so that a stream whose frame size changes (or a second detector on the context)
/// gets its own sizes pooled instead of the old ones holding the space for ever.
pub(crate) struct BufferPool {
    free: Mutex<FreeBuffers>,
    /// The most bytes kept.
    capacity: u64,
    /// The context's GL lock (buffers over the limit are destroyed under it).
    gl_lock: Option<crate::context::GlSerial>,
}

/// The pool's buffers: by size, each size's oldest first, with the order they came back in.
#[derive(Default)]
struct FreeBuffers {
    by_size: std::collections::HashMap<u64, std::collections::VecDeque<(u64, wgpu::Buffer)>>,
    /// `(sequence number, size)` of every free buffer, oldest first.
    order: std::collections::BTreeMap<u64, u64>,
    bytes: u64,
    next: u64,
}

impl BufferPool {
    /// The most bytes of free buffers kept.
    pub(crate) const MAX_BYTES: u64 = 256 << 20;

    pub(crate) fn new(gl_lock: Option<crate::context::GlSerial>) -> Self {
        Self::with_capacity(Self::MAX_BYTES, gl_lock)
    }

    fn with_capacity(capacity: u64, gl_lock: Option<crate::context::GlSerial>) -> Self {
        BufferPool {
            free: Mutex::default(),
            capacity,
            gl_lock,
        }
    }

    /// The most recently returned free buffer of `size` bytes, if any.
    fn take(&self, size: u64) -> Option<wgpu::Buffer> {
        let mut free = self.free.lock().unwrap_or_else(|e| e.into_inner());
        let list = free.by_size.get_mut(&size)?;
        let (seq, b) = list.pop_back()?;
        if list.is_empty() {
            free.by_size.remove(&size);
        }
        free.order.remove(&seq);
        free.bytes -= size;
        Some(b)
    }

    fn give(&self, buf: wgpu::Buffer) {
        let _g = crate::context::gl_serial(&self.gl_lock);
        let size = buf.size();
        if size > self.capacity {
            return;
        }
        let mut evicted = Vec::new();
        {
            let mut free = self.free.lock().unwrap_or_else(|e| e.into_inner());
            let seq = free.next;
            free.next += 1;
            free.by_size.entry(size).or_default().push_back((seq, buf));
            free.order.insert(seq, size);
            free.bytes += size;
            while free.bytes > self.capacity {
                let Some((_, old)) = free.order.pop_first() else {
                    break;
                };
                let list = free
                    .by_size
                    .get_mut(&old)
                    .expect("an ordered buffer is listed");
                let (_, b) = list.pop_front().expect("the oldest of its size");
                if list.is_empty() {
                    free.by_size.remove(&old);
                }
                free.bytes -= old;
                evicted.push(b);
            }
        }
        // Destroyed outside the pool's lock (under the GL lock, held above).
        drop(evicted);
    }

    /// Bytes of free buffers held.
    pub(crate) fn free_bytes(&self) -> u64 {
        self.free.lock().unwrap_or_else(|e| e.into_inner()).bytes
    }

    /// Free buffers held.
    pub(crate) fn free_buffers(&self) -> u64 {
        self.free
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .order
            .len() as u64
    }
}

/// The size of the buffer an image of `bytes` gets: `bytes` rounded up to the next of eight
/// steps an octave (at most 12.5 % more; 256 bytes at least), so that images of nearby sizes
/// share pooled buffers. With exact sizes, a caller whose frame size changes often (crops,
/// pyramids of varied frames, the generated inputs of `tests/robustness.rs`) made a new
/// buffer of a new size nearly every call, and the pool filled with thousands of single-use
/// sizes: on lavapipe 40,000 random-size morphology calls held 16,400 buffers and the
/// process grew by 354 MiB, still rising by 2.5 KB a call once the pool was full.
pub(crate) fn size_class(bytes: u64) -> u64 {
    if bytes <= 256 {
        return 256;
    }
    let top = 63 - (bytes - 1).leading_zeros();
    let step = 1u64 << (top - 3);
    bytes.div_ceil(step) * step
}

/// A GPU image buffer that goes back to its pool when the last image holding it is dropped.
///
/// Only kernel outputs are pooled. Reuse is safe because everything that writes them is
/// recorded in a command encoder (the clear on reuse, the kernels), never by
/// `Queue::write_buffer` (uploads take fresh buffers), and commands run in submission order:
/// a recorder that reuses a buffer another, unsubmitted recorder still reads writes it only
/// within its own command buffer, and the other's own writes come before its reads.
struct PooledBuffer {
    buf: Option<wgpu::Buffer>,
    /// Where it goes back (none for uploads, which are never pooled).
    pool: std::sync::Weak<BufferPool>,
    /// The context's GL lock, under which it is pooled or destroyed.
    lock: Option<crate::context::GlSerial>,
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        let _g = crate::context::gl_serial(&self.lock);
        if let Some(b) = self.buf.take() {
            match self.pool.upgrade() {
                Some(p) => p.give(b),
                None => drop(b),
            }
        }
    }
}

/// An image that lives where the context's kernels run: a GPU buffer, or host memory on the
/// CPU reference. Cloning is cheap (the storage is shared); kernels never write their inputs.
#[derive(Clone)]
pub struct DeviceImage {
    width: u32,
    height: u32,
    format: PixelFormat,
    storage: Arc<Storage>,
}

impl std::fmt::Debug for DeviceImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = match *self.storage {
            Storage::Gpu(_) => "gpu",
            Storage::Cpu(_) => "cpu",
        };
        write!(
            f,
            "DeviceImage<{:?}>({}x{}, {at})",
            self.format, self.width, self.height
        )
    }
}

impl DeviceImage {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// `(width, height)` in pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    /// The pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }
    /// Words per row in the GPU buffer.
    pub fn stride_words(&self) -> u32 {
        self.format.stride_words(self.width)
    }

    /// Bytes of the image's pixels in a GPU buffer (its buffer may be larger: see
    /// [`size_class`]).
    pub(crate) fn byte_len(&self) -> u64 {
        (self.stride_words() as u64 * self.height as u64).max(1) * 4
    }

    pub(crate) fn from_cpu<T: Pixel>(img: Image<T>) -> DeviceImage {
        DeviceImage {
            width: img.width(),
            height: img.height(),
            format: T::FORMAT,
            storage: Arc::new(Storage::Cpu(Arc::new(img))),
        }
    }

    pub(crate) fn from_buffer(
        width: u32,
        height: u32,
        format: PixelFormat,
        buffer: wgpu::Buffer,
        gpu: &Gpu,
    ) -> DeviceImage {
        DeviceImage {
            width,
            height,
            format,
            storage: Arc::new(Storage::Gpu(PooledBuffer {
                buf: Some(buffer),
                pool: std::sync::Weak::new(),
                lock: gpu.gl_lock.clone(),
            })),
        }
    }

    /// The host image, when this lives on the CPU reference.
    pub(crate) fn cpu<T: Pixel>(&self) -> Option<&Image<T>> {
        match &*self.storage {
            Storage::Cpu(a) => a.downcast_ref::<Image<T>>(),
            Storage::Gpu(_) => None,
        }
    }

    pub(crate) fn buffer(&self) -> Option<&wgpu::Buffer> {
        match &*self.storage {
            Storage::Gpu(b) => b.buf.as_ref(),
            Storage::Cpu(_) => None,
        }
    }

    /// Fails unless the image holds `format` pixels.
    pub fn expect_format(&self, arg: &'static str, format: PixelFormat) -> Result<()> {
        if self.format != format {
            return Err(Error::invalid(
                arg,
                format!("expected {format:?} pixels, got {:?}", self.format),
            ));
        }
        Ok(())
    }
}

enum SliceStorage<T> {
    Gpu(crate::context::SerialBuffer),
    Cpu(Vec<T>),
}

/// A typed list on the device: `len` values of a plain type `T` (`u32`, `i32`, `f32`, or a
/// `#[repr(C)]` [`bytemuck::Pod`] struct), for results that are not images — Hough peaks and
/// segments, tables, populations, corners, flow. On the CPU reference it is a host `Vec`.
/// Cloning is cheap (the storage is shared).
///
/// Upload with [`Recorder::upload_slice`], read back with [`Recorder::readback_slice`]; like a
/// [`DeviceImage`] it stays on the device between the stages of one submission.
pub struct DeviceBuffer<T> {
    len: usize,
    storage: Arc<SliceStorage<T>>,
}

impl<T> Clone for DeviceBuffer<T> {
    fn clone(&self) -> Self {
        DeviceBuffer {
            len: self.len,
            storage: self.storage.clone(),
        }
    }
}

impl<T> std::fmt::Debug for DeviceBuffer<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = match *self.storage {
            SliceStorage::Gpu(_) => "gpu",
            SliceStorage::Cpu(_) => "cpu",
        };
        write!(
            f,
            "DeviceBuffer<{}>({} values, {at})",
            std::any::type_name::<T>(),
            self.len
        )
    }
}

impl<T: bytemuck::Pod> DeviceBuffer<T> {
    /// The number of values.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the buffer holds no value.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The values, when this lives on the CPU reference.
    pub(crate) fn cpu(&self) -> Option<&[T]> {
        match &*self.storage {
            SliceStorage::Cpu(v) => Some(v),
            SliceStorage::Gpu(_) => None,
        }
    }

    /// The GPU buffer (at least 4 bytes, so that an empty list can still be bound).
    pub(crate) fn buffer(&self) -> Option<&wgpu::Buffer> {
        match &*self.storage {
            SliceStorage::Gpu(b) => Some(b),
            SliceStorage::Cpu(_) => None,
        }
    }

    pub(crate) fn from_cpu(values: Vec<T>) -> DeviceBuffer<T> {
        DeviceBuffer {
            len: values.len(),
            storage: Arc::new(SliceStorage::Cpu(values)),
        }
    }
}

/// Bytes of `len` values of `T`, checked against `u64`.
fn slice_bytes<T>(what: &'static str, len: usize) -> Result<u64> {
    (len as u64)
        .checked_mul(std::mem::size_of::<T>() as u64)
        .ok_or(Error::TooLarge {
            what,
            size: u64::MAX,
            limit: u64::MAX,
        })
}

fn row_bytes(format: PixelFormat, width: u32) -> usize {
    format.stride_words(width) as usize * 4
}

/// Packs an image into the GPU layout (rows padded to whole words with zeros).
pub fn pack<T: Pixel>(img: &Image<T>) -> Vec<u8> {
    let rb = row_bytes(T::FORMAT, img.width());
    let bytes_pp = (T::FORMAT.bits() / 8) as usize;
    let mut out = vec![0u8; rb * img.height() as usize];
    for y in 0..img.height() {
        let dst = &mut out[y as usize * rb..(y as usize + 1) * rb];
        for (i, p) in img.row(y).iter().enumerate() {
            let b = p.to_bits().to_le_bytes();
            dst[i * bytes_pp..(i + 1) * bytes_pp].copy_from_slice(&b[..bytes_pp]);
        }
    }
    out
}

/// Unpacks GPU-layout bytes into an image.
pub fn unpack<T: Pixel>(width: u32, height: u32, bytes: &[u8]) -> Result<Image<T>> {
    let rb = row_bytes(T::FORMAT, width);
    let bytes_pp = (T::FORMAT.bits() / 8) as usize;
    if bytes.len() < rb * height as usize {
        return Err(Error::invalid("bytes", "shorter than the image"));
    }
    let mut img = Image::<T>::new(width, height)?;
    for y in 0..height {
        let src = &bytes[y as usize * rb..];
        for (i, p) in img.row_mut(y).iter_mut().enumerate() {
            let mut b = [0u8; 4];
            b[..bytes_pp].copy_from_slice(&src[i * bytes_pp..(i + 1) * bytes_pp]);
            *p = T::from_bits(u32::from_le_bytes(b));
        }
    }
    Ok(img)
}

/// Records kernel calls into one command submission; intermediates stay on the device.
///
/// ```no_run
/// # use vehicle_vision::{Backend, Context, Image, morphology::StructuringElement};
/// # fn main() -> vehicle_vision::Result<()> {
/// let ctx = Context::new(Backend::Auto)?;
/// let frame = Image::<u8>::filled(176, 144, 128)?;
/// let mut rec = ctx.recorder();
/// let a = rec.upload(&frame)?;
/// let b = rec.erode(&a, StructuringElement::rect(5, 5), 1)?;
/// let c = rec.dilate(&b, StructuringElement::rect(5, 5), 1)?;
/// let out = rec.readback::<u8>(&c)?;
/// rec.submit()?;
/// let opened: Image<u8> = out.wait()?;
/// # Ok(()) }
/// ```
///
/// On the CPU reference every call runs at once and `submit` does nothing more.
pub struct Recorder<'c> {
    pub(crate) ctx: &'c Context,
    encoder: Option<wgpu::CommandEncoder>,
    uniforms: crate::dispatch::UniformArena,
    submitted: Arc<AtomicBool>,
}

impl Drop for Recorder<'_> {
    /// A recorder dropped unsubmitted records nothing, but its uploads went to the queue's
    /// pending writes, which hold their buffers until the next submission: an empty one
    /// releases them (else a loop of abandoned recorders grew the device's buffers by two a
    /// recorder; `tests/context.rs` counts them).
    fn drop(&mut self) {
        let Some(g) = self.ctx.gpu() else { return };
        let _g = g.gl_serial();
        if self.encoder.take().is_some() {
            g.queue.submit(std::iter::empty());
        }
        // The uniform chunks are destroyed under the lock too.
        drop(std::mem::take(&mut self.uniforms));
    }
}

impl Context {
    /// A new recorder on this context.
    pub fn recorder(&self) -> Recorder<'_> {
        let encoder = self.gpu().map(|g| {
            g.device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("vehicle-vision recorder"),
                })
        });
        Recorder {
            ctx: self,
            encoder,
            uniforms: Default::default(),
            submitted: Arc::new(AtomicBool::new(false)),
        }
    }

    /// Uploads `img`, runs `f` in one submission and reads its result back (blocking).
    pub fn run<T: Pixel, U: Pixel>(
        &self,
        img: &Image<T>,
        f: impl FnOnce(&mut Recorder<'_>, &DeviceImage) -> Result<DeviceImage>,
    ) -> Result<Image<U>> {
        let mut rec = self.recorder();
        let input = rec.upload(img)?;
        let out = f(&mut rec, &input)?;
        let rb = rec.readback::<U>(&out)?;
        rec.submit()?;
        rb.wait()
    }

    /// Copies a device buffer back to the host in its own submission (blocking).
    pub fn download_slice<T: bytemuck::Pod>(&self, buf: &DeviceBuffer<T>) -> Result<Vec<T>> {
        let mut rec = self.recorder();
        let rb = rec.readback_slice(buf)?;
        rec.submit()?;
        rb.wait()
    }

    /// Copies a device image back to the host in its own submission (blocking).
    pub fn download<T: Pixel>(&self, img: &DeviceImage) -> Result<Image<T>> {
        let mut rec = self.recorder();
        let rb = rec.readback::<T>(img)?;
        rec.submit()?;
        rb.wait()
    }
}

impl<'c> Recorder<'c> {
    /// The context this recorder records on.
    pub fn context(&self) -> &'c Context {
        self.ctx
    }

    pub(crate) fn gpu(&self) -> Option<&'c Arc<Gpu>> {
        self.ctx.gpu()
    }

    /// Allocates a zeroed storage buffer of `words` 32-bit words, checking the limits.
    pub(crate) fn alloc_words(&self, what: &'static str, words: u64) -> Result<wgpu::Buffer> {
        self.alloc_words_with(what, words, wgpu::BufferUsages::empty())
    }

    /// [`Recorder::alloc_words`] with extra usages (`INDIRECT` for dispatch arguments).
    pub(crate) fn alloc_words_with(
        &self,
        what: &'static str,
        words: u64,
        extra: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer> {
        let g = self.gpu().expect("alloc on a GPU context");
        let _g = g.gl_serial();
        g.check_lost()?;
        let bytes = (words.max(1)) * 4;
        let limit = self.ctx.max_buffer_bytes();
        if bytes > limit {
            return Err(Error::TooLarge {
                what,
                size: bytes,
                limit,
            });
        }
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST
            | extra;
        g.new_buffer(what, bytes, usage)
    }

    /// A new image of the given size and format on the device, zeroed: a buffer from the
    /// context's pool when one of the size is free (cleared first), else a new one.
    pub(crate) fn alloc_image(
        &mut self,
        width: u32,
        height: u32,
        format: PixelFormat,
    ) -> Result<DeviceImage> {
        let words = format.stride_words(width) as u64 * height as u64;
        let g = self.gpu().expect("alloc on a GPU context");
        g.check_lost()?;
        let mut bytes = size_class(words.max(1) * 4);
        if bytes > self.ctx.max_buffer_bytes() {
            // The image itself may still fit: its exact size, unpooled sizes being rare.
            bytes = words.max(1) * 4;
        }
        let buf = match g.pool.take(bytes) {
            Some(b) => {
                let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
                enc.clear_buffer(&b, 0, None);
                b
            }
            None => self.alloc_words("image buffer", bytes / 4)?,
        };
        Ok(DeviceImage {
            width,
            height,
            format,
            storage: Arc::new(Storage::Gpu(PooledBuffer {
                buf: Some(buf),
                pool: Arc::downgrade(&g.pool),
                lock: g.gl_lock.clone(),
            })),
        })
    }

    /// Records a dispatch (see [`Gpu::dispatch`]).
    pub(crate) fn dispatch<P: crate::dispatch::Uniform>(
        &mut self,
        k: Kernel,
        params: &P,
        bindings: &[(u32, &wgpu::Buffer)],
        groups: [u32; 3],
    ) -> Result<()> {
        self.record(k, params, bindings, Groups::Direct(groups))
    }

    /// Records a dispatch whose workgroup counts a previous kernel wrote into `args`.
    pub(crate) fn dispatch_indirect<P: crate::dispatch::Uniform>(
        &mut self,
        k: Kernel,
        params: &P,
        bindings: &[(u32, &wgpu::Buffer)],
        args: &wgpu::Buffer,
    ) -> Result<()> {
        self.record(k, params, bindings, Groups::Indirect(args))
    }

    fn record<P: crate::dispatch::Uniform>(
        &mut self,
        k: Kernel,
        params: &P,
        bindings: &[(u32, &wgpu::Buffer)],
        groups: Groups<'_>,
    ) -> Result<()> {
        let g = self.gpu().expect("dispatch on a GPU context");
        let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
        let params = bytemuck::bytes_of(params);
        g.dispatch(enc, &mut self.uniforms, k, params, bindings, groups)
    }

    /// Records a copy of `words` words from `src` (starting at word `src_word`) to the start
    /// of `dst`.
    pub(crate) fn copy_words(
        &mut self,
        src: &wgpu::Buffer,
        src_word: u64,
        dst: &wgpu::Buffer,
        words: u64,
    ) {
        let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
        enc.copy_buffer_to_buffer(src, src_word * 4, dst, 0, words * 4);
    }

    /// Records a whole-buffer copy of `src` into a new image.
    pub(crate) fn copy(&mut self, src: &DeviceImage) -> Result<DeviceImage> {
        if let Some(b) = src.buffer() {
            let out = self.alloc_image(src.width, src.height, src.format)?;
            let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
            enc.copy_buffer_to_buffer(b, 0, out.buffer().unwrap(), 0, src.byte_len());
            Ok(out)
        } else {
            Ok(src.clone())
        }
    }

    /// Uploads a host image. On a GPU the copy happens at the start of [`Recorder::submit`].
    pub fn upload<T: Pixel>(&mut self, img: &Image<T>) -> Result<DeviceImage> {
        crate::image::ensure_not_empty("img", img)?;
        match self.gpu() {
            None => Ok(DeviceImage::from_cpu(img.clone())),
            Some(g) => {
                // A fresh buffer, never pooled: `Queue::write_buffer` lands at the next
                // submission of any recorder, so a buffer it writes must not be shared (see
                // `PooledBuffer`).
                let words = T::FORMAT.stride_words(img.width()) as u64 * img.height() as u64;
                let buf = self.alloc_words("uploaded image", words)?;
                let out = DeviceImage::from_buffer(img.width(), img.height(), T::FORMAT, buf, g);
                let _g = g.gl_serial();
                g.queue.write_buffer(out.buffer().unwrap(), 0, &pack(img));
                Ok(out)
            }
        }
    }

    /// Records a copy of `img` to a host-readable buffer; the returned [`Readback`] yields
    /// the image once this recorder has been submitted.
    pub fn readback<T: Pixel>(&mut self, img: &DeviceImage) -> Result<Readback<T>> {
        img.expect_format("img", T::FORMAT)?;
        let inner = match (self.gpu(), img.buffer()) {
            (Some(g), Some(buf)) => {
                let staging = g.staging("readback", img.byte_len())?;
                let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
                enc.copy_buffer_to_buffer(buf, 0, &staging, 0, img.byte_len());
                ReadbackInner::Gpu {
                    gpu: g.clone(),
                    staging,
                    width: img.width,
                    height: img.height,
                }
            }
            _ => ReadbackInner::Cpu(
                img.cpu::<T>()
                    .ok_or_else(|| Error::invalid("img", "image belongs to another backend"))?
                    .clone(),
            ),
        };
        Ok(Readback {
            inner,
            submitted: self.submitted.clone(),
        })
    }

    /// A new list of `len` values on the GPU (zeroed), for a kernel to fill.
    pub(crate) fn alloc_slice<T: bytemuck::Pod>(
        &self,
        what: &'static str,
        len: usize,
    ) -> Result<DeviceBuffer<T>> {
        let bytes = slice_bytes::<T>(what, len)?;
        let buf = self.alloc_words(what, bytes.div_ceil(4))?;
        Ok(DeviceBuffer {
            len,
            storage: Arc::new(SliceStorage::Gpu(crate::context::SerialBuffer::new(
                buf,
                &self.gpu().expect("alloc on a GPU context").gl_lock,
            ))),
        })
    }

    /// Uploads a host slice (it may be empty). On a GPU the copy happens at the start of
    /// [`Recorder::submit`].
    pub fn upload_slice<T: bytemuck::Pod>(&mut self, values: &[T]) -> Result<DeviceBuffer<T>> {
        let Some(g) = self.gpu() else {
            return Ok(DeviceBuffer::from_cpu(values.to_vec()));
        };
        let out = self.alloc_slice::<T>("uploaded list (bytes)", values.len())?;
        let bytes: &[u8] = bytemuck::cast_slice(values);
        let _g = g.gl_serial();
        if bytes.len().is_multiple_of(4) {
            g.queue.write_buffer(out.buffer().unwrap(), 0, bytes);
        } else {
            // Writes are whole words; the buffer is rounded up to them.
            let mut padded = bytes.to_vec();
            padded.resize(bytes.len().div_ceil(4) * 4, 0);
            g.queue.write_buffer(out.buffer().unwrap(), 0, &padded);
        }
        Ok(out)
    }

    /// Records a copy of `buf` to a host-readable buffer; the returned [`SliceReadback`]
    /// yields the values once this recorder has been submitted.
    pub fn readback_slice<T: bytemuck::Pod>(
        &mut self,
        buf: &DeviceBuffer<T>,
    ) -> Result<SliceReadback<T>> {
        let inner = match (self.gpu(), buf.buffer()) {
            (Some(g), Some(b)) => {
                let staging = g.staging("list readback", b.size())?;
                let enc = self.encoder.as_mut().expect("GPU recorder has an encoder");
                enc.copy_buffer_to_buffer(b, 0, &staging, 0, b.size());
                SliceInner::Gpu {
                    gpu: g.clone(),
                    staging,
                    len: buf.len,
                }
            }
            (None, None) => SliceInner::Cpu(buf.cpu().unwrap().to_vec()),
            _ => return Err(Error::invalid("buf", "buffer belongs to another backend")),
        };
        Ok(SliceReadback {
            inner,
            submitted: self.submitted.clone(),
        })
    }

    /// Submits everything recorded, in order, as one command buffer. Errors from recording
    /// (validation, out of memory, device lost) surface here.
    pub fn submit(mut self) -> Result<()> {
        self.submitted.store(true, Ordering::Release);
        let (Some(g), Some(enc)) = (self.gpu(), self.encoder.take()) else {
            return Ok(());
        };
        g.check_lost()?;
        // Errors of the recording (which opens no scope) surface at this check.
        g.check_lost()?;
        let _g = g.gl_serial();
        let oom = g.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = g.device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.uniforms.flush(&g.queue);
        g.queue.submit([enc.finish()]);
        let val = pollster::block_on(val.pop());
        let oom = pollster::block_on(oom.pop());
        if let Some(e) = oom {
            return Err(Error::OutOfMemory(e.to_string()));
        }
        if g.gl_out_of_memory() {
            return Err(Error::OutOfMemory(
                "GL_OUT_OF_MEMORY during the submission".into(),
            ));
        }
        if let Some(e) = val {
            return Err(Error::Shader(e.to_string()));
        }
        g.check_lost()
    }

    /// True when this recorder runs on a GPU (false: CPU reference, calls run at once).
    pub fn is_gpu(&self) -> bool {
        self.encoder.is_some()
    }

    /// Checks that every image is on this recorder's backend and has `format`.
    pub(crate) fn check_inputs(
        &self,
        format: PixelFormat,
        imgs: &[(&'static str, &DeviceImage)],
    ) -> Result<()> {
        for (arg, img) in imgs {
            img.expect_format(arg, format)?;
            if img.buffer().is_some() != self.is_gpu() {
                return Err(Error::invalid(arg, "image belongs to another backend"));
            }
        }
        Ok(())
    }
}

enum ReadbackInner<T> {
    Gpu {
        gpu: Arc<Gpu>,
        staging: crate::context::SerialBuffer,
        width: u32,
        height: u32,
    },
    Cpu(Image<T>),
}

/// A pending copy of a device image to the host (see [`Recorder::readback`]).
pub struct Readback<T> {
    inner: ReadbackInner<T>,
    submitted: Arc<AtomicBool>,
}

#[derive(Default)]
struct MapState {
    done: Option<std::result::Result<(), String>>,
    waker: Option<Waker>,
}

impl<T: Pixel> Readback<T> {
    fn check_submitted(&self) -> Result<()> {
        if !self.submitted.load(Ordering::Acquire) {
            return Err(Error::invalid(
                "readback",
                "waited on before its recorder was submitted",
            ));
        }
        Ok(())
    }

    fn finish(gpu: &Gpu, staging: &wgpu::Buffer, width: u32, height: u32) -> Result<Image<T>> {
        let _g = gpu.gl_serial();
        let data = staging
            .get_mapped_range(..)
            .map_err(|e| Error::DeviceLost(format!("mapping the readback failed: {e}")))?;
        let img = unpack::<T>(width, height, &data);
        drop(data);
        staging.unmap();
        gpu.check_lost()?;
        img
    }

    /// Blocks until the copy is done and returns the image.
    pub fn wait(self) -> Result<Image<T>> {
        self.check_submitted()?;
        match self.inner {
            ReadbackInner::Cpu(img) => Ok(img),
            ReadbackInner::Gpu {
                gpu,
                staging,
                width,
                height,
            } => {
                map_blocking(&gpu, &staging)?;
                Self::finish(&gpu, &staging, width, height)
            }
        }
    }

    /// The same as [`Readback::wait`] for async callers: a background thread waits on the
    /// device, so the executor is never blocked.
    pub fn into_future(self) -> impl Future<Output = Result<Image<T>>> + Send {
        ReadbackFuture {
            readback: Some(self),
            state: Arc::new(Mutex::new(MapState::default())),
            started: false,
        }
    }
}

/// Maps `staging` for reading and blocks until it is mapped.
fn map_blocking(gpu: &Gpu, staging: &wgpu::Buffer) -> Result<()> {
    let state = Arc::new((Mutex::new(MapState::default()), std::sync::Condvar::new()));
    let s2 = state.clone();
    {
        let _g = gpu.gl_serial();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            s2.0.lock().unwrap().done = Some(r.map_err(|e| e.to_string()));
            s2.1.notify_all();
        });
    }
    // Another thread polling the same device may be the one that runs our
    // callback, after our own poll returns: wait for it, polling again now and then.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let done = loop {
        {
            let _g = gpu.gl_serial();
            gpu.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::DeviceLost(format!("waiting for the GPU: {e}")))?;
        }
        let st = state.0.lock().unwrap();
        let (mut st, _) = state
            .1
            .wait_timeout_while(st, std::time::Duration::from_millis(5), |s| {
                s.done.is_none()
            })
            .unwrap();
        if let Some(d) = st.done.take() {
            break Some(d);
        }
        if std::time::Instant::now() > deadline {
            break None;
        }
    };
    match done {
        Some(Ok(())) => Ok(()),
        Some(Err(e)) => Err(Error::DeviceLost(format!("readback failed: {e}"))),
        None => Err(Error::DeviceLost("readback never completed".into())),
    }
}

enum SliceInner<T> {
    Gpu {
        gpu: Arc<Gpu>,
        staging: crate::context::SerialBuffer,
        len: usize,
    },
    Cpu(Vec<T>),
}

/// A pending copy of a [`DeviceBuffer`] to the host (see [`Recorder::readback_slice`]).
pub struct SliceReadback<T> {
    inner: SliceInner<T>,
    submitted: Arc<AtomicBool>,
}

impl<T: bytemuck::Pod> SliceReadback<T> {
    /// Blocks until the copy is done and returns the values.
    pub fn wait(self) -> Result<Vec<T>> {
        if !self.submitted.load(Ordering::Acquire) {
            return Err(Error::invalid(
                "readback",
                "waited on before its recorder was submitted",
            ));
        }
        match self.inner {
            SliceInner::Cpu(v) => Ok(v),
            SliceInner::Gpu { gpu, staging, len } => {
                map_blocking(&gpu, &staging)?;
                let _g = gpu.gl_serial();
                let data = staging
                    .get_mapped_range(..)
                    .map_err(|e| Error::DeviceLost(format!("mapping the readback failed: {e}")))?;
                let mut out = vec![T::zeroed(); len];
                let n = std::mem::size_of_val(out.as_slice());
                bytemuck::cast_slice_mut::<T, u8>(&mut out).copy_from_slice(&data[..n]);
                drop(data);
                staging.unmap();
                gpu.check_lost()?;
                Ok(out)
            }
        }
    }
}

struct ReadbackFuture<T> {
    readback: Option<Readback<T>>,
    state: Arc<Mutex<MapState>>,
    started: bool,
}

// No field is structurally pinned.
impl<T> Unpin for ReadbackFuture<T> {}

impl<T: Pixel> Future for ReadbackFuture<T> {
    type Output = Result<Image<T>>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> Poll<Self::Output> {
        let this = &mut *self;
        let Some(rb) = this.readback.as_ref() else {
            return Poll::Ready(Err(Error::invalid("readback", "polled after completion")));
        };
        if let Err(e) = rb.check_submitted() {
            this.readback = None;
            return Poll::Ready(Err(e));
        }
        if let ReadbackInner::Cpu(_) = rb.inner {
            return Poll::Ready(this.readback.take().unwrap().wait());
        }
        {
            let mut st = this.state.lock().unwrap();
            if let Some(done) = st.done.take() {
                drop(st);
                let rb = this.readback.take().unwrap();
                let ReadbackInner::Gpu {
                    gpu,
                    staging,
                    width,
                    height,
                } = rb.inner
                else {
                    unreachable!()
                };
                return Poll::Ready(match done {
                    Ok(()) => Readback::<T>::finish(&gpu, &staging, width, height),
                    Err(e) => Err(Error::DeviceLost(format!("readback failed: {e}"))),
                });
            }
            st.waker = Some(cx.waker().clone());
        }
        if !this.started {
            this.started = true;
            if let ReadbackInner::Gpu { gpu, staging, .. } = &rb.inner {
                let s2 = this.state.clone();
                {
                    let _g = gpu.gl_serial();
                    staging.map_async(wgpu::MapMode::Read, .., move |r| {
                        let mut st = s2.lock().unwrap();
                        st.done = Some(r.map_err(|e| e.to_string()));
                        if let Some(w) = st.waker.take() {
                            w.wake();
                        }
                    });
                }
                let gpu = gpu.clone();
                let s3 = this.state.clone();
                std::thread::spawn(move || {
                    let polled = {
                        let _g = gpu.gl_serial();
                        gpu.device.poll(wgpu::PollType::wait_indefinitely())
                    };
                    if let Err(e) = polled {
                        let mut st = s3.lock().unwrap();
                        if st.done.is_none() {
                            st.done = Some(Err(e.to_string()));
                        }
                        if let Some(w) = st.waker.take() {
                            w.wake();
                        }
                    }
                });
            }
        }
        Poll::Pending
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pack_unpack_round_trip() {
        let img = Image::<u8>::from_fn(7, 3, |x, y| (x * 10 + y) as u8).unwrap();
        let p = pack(&img);
        assert_eq!(p.len(), 2 * 4 * 3);
        assert_eq!(&p[..8], &[0, 10, 20, 30, 40, 50, 60, 0]);
        assert_eq!(unpack::<u8>(7, 3, &p).unwrap(), img);
        let s = Image::<i16>::from_fn(3, 2, |x, y| x as i16 - 5 * y as i16).unwrap();
        assert_eq!(unpack::<i16>(3, 2, &pack(&s)).unwrap(), s);
    }

    /// Size classes: at least the size asked, at most 12.5 % over it (256 bytes at least),
    /// whole words, and the same class for every size between two classes.
    #[test]
    fn a_size_class_holds_the_size_with_at_most_an_eighth_more() {
        assert_eq!(size_class(1), 256);
        assert_eq!(size_class(256), 256);
        assert_eq!(size_class(257), 288);
        assert_eq!(size_class(1 << 20), 1 << 20);
        assert_eq!(size_class(1280 * 720), 983_040);
        let mut classes = std::collections::BTreeSet::new();
        for b in (4..=1u64 << 22).step_by(4) {
            let c = size_class(b);
            assert!(c >= b && c.is_multiple_of(4), "{b} -> {c}");
            assert!(
                b <= 256 || c * 8 <= b * 9,
                "{b} -> {c} wastes over an eighth"
            );
            assert_eq!(size_class(c), c, "a class is its own class");
            classes.insert(c);
        }
        // Eight classes an octave from 256 bytes to 4 MiB, and 256 itself.
        assert_eq!(classes.len(), 14 * 8 + 1);
    }

    /// The pool keeps the most recently returned buffers within its capacity: a new size
    /// pushes the oldest out, a take gives the newest of its size, and the byte count
    /// follows.
    #[test]
    fn the_pool_keeps_the_newest_buffers_within_its_capacity() {
        let ctx = match crate::Context::new(crate::Backend::Vulkan) {
            Ok(c) => c,
            Err(e) if std::env::var_os("VV_REQUIRE_GPU").is_none() => {
                eprintln!("no Vulkan adapter ({e}): skipped");
                return;
            }
            Err(e) => panic!("VV_REQUIRE_GPU is set and Vulkan failed: {e}"),
        };
        let g = ctx.gpu().expect("a GPU context");
        let buffer = |size: u64, label: &'static str| {
            g.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        };
        let pool = BufferPool::with_capacity(4096, None);
        for _ in 0..4 {
            pool.give(buffer(1024, "a"));
        }
        assert_eq!(pool.free_bytes(), 4096);
        // Over the capacity alone: not kept.
        pool.give(buffer(8192, "huge"));
        assert_eq!(pool.free_bytes(), 4096);
        // A new size: the oldest 1 KiB buffers make room for it.
        pool.give(buffer(2048, "b"));
        assert_eq!(pool.free_bytes(), 4096);
        assert!(pool.take(2048).is_some());
        assert!(pool.take(2048).is_none());
        assert_eq!(pool.free_buffers(), 2);
        let kept = std::iter::from_fn(|| pool.take(1024)).count();
        assert_eq!(kept, 2, "two of the four 1 KiB buffers went to make room");
        assert_eq!(pool.free_bytes(), 0);
        // The newest of a size comes back first.
        pool.give(buffer(1024, "older"));
        pool.give(buffer(1024, "newer"));
        let b = pool.take(1024).expect("two are free");
        assert_eq!(pool.free_bytes(), 1024);
        drop(b);
        pool.give(buffer(3072, "c"));
        pool.give(buffer(1024, "d"));
        // "older" (the only 1 KiB one left before "d") was the oldest: evicted for "d".
        assert_eq!(pool.free_bytes(), 4096);
        assert!(pool.take(3072).is_some());
        assert!(pool.take(1024).is_some());
        assert!(pool.take(1024).is_none());
    }
}
