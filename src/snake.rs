//! Greedy active contours (snakes) on the GPU: `shaders/snake.wgsl`. Many contours converge in
//! one dispatch, one workgroup a contour; the result equals [`vehicle_vision_cpu::snake`]
//! point for point (see there for the energy, its integer scaling and the stop rule).
//!
//! # Example
//! ```
//! use vehicle_vision::snake::{snakes_on_edges, Contour, SnakeParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A bright bar, columns 40..60: a wide ellipse around its axis closes on its sides.
//! let img = Image::<u8>::from_fn(100, 80, |x, y| {
//!     if (40..60).contains(&x) && (10..70).contains(&y) { 200 } else { 20 }
//! })?;
//! let mut contours = vec![Contour::ellipse(32, 99, 30, 8, 72)];
//! let status = snakes_on_edges(&ctx, &img, 100, &mut contours, &SnakeParams::default())?;
//! let (x1, _, x2, _) = contours[0].bbox();
//! assert!((37..=42).contains(&x1) && (57..=62).contains(&x2), "{x1} {x2}");
//! assert!(status[0].iterations > 1);
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceBuffer, DeviceImage, Recorder, SliceReadback};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Border, Context, Error, Image, PixelFormat, Result};
use vehicle_vision_cpu::snake as cpu;
pub use vehicle_vision_cpu::snake::{
    isqrt, Contour, SnakeParams, SnakeStatus, SnakeWeights, MAX_COORD, MAX_ITERATIONS, MAX_POINTS,
    MIN_POINTS,
};

const FIELD: Kernel = Kernel {
    family: "snake",
    entry: "field",
};
const EVOLVE: Kernel = Kernel {
    family: "snake",
    entry: "evolve",
};

crate::dispatch::uniform!(
    "snake",
    /// The uniform of `shaders/snake.wgsl`.
    Params {
        width: u32,
        height: u32,
        count: u32,
        radius: u32,
        max_iter: u32,
        min_moved: u32,
        floor: u32,
        tv: i32,
        stride16: u32,
        w_cont: u32,
        w_curv: u32,
        w_fourth: u32,
        w_axis: u32,
        w_dist: u32,
        w_grad: u32,
        _p0: u32,
    }
);

fn uniforms(w: u32, h: u32, count: u32, p: &SnakeParams, w8: [u32; 6], tv: i32) -> Params {
    Params {
        width: w,
        height: h,
        count,
        radius: p.radius,
        max_iter: p.max_iterations,
        min_moved: p.min_moved,
        floor: p.floor,
        tv,
        stride16: PixelFormat::I16.stride_words(w),
        w_cont: w8[0],
        w_curv: w8[1],
        w_fourth: w8[2],
        w_axis: w8[3],
        w_dist: w8[4],
        w_grad: w8[5],
        _p0: 0,
    }
}

/// Contours on their way back from the device: [`PendingSnakes::wait`] gives them.
pub struct PendingSnakes {
    inner: Pending,
    contours: Vec<Contour>,
}

enum Pending {
    Cpu(Vec<SnakeStatus>),
    Gpu(SliceReadback<i32>, SliceReadback<u32>),
}

impl PendingSnakes {
    /// The converged contours (in the order given) and their statuses, after the submission.
    pub fn wait(self) -> Result<(Vec<Contour>, Vec<SnakeStatus>)> {
        let mut contours = self.contours;
        let status = match self.inner {
            Pending::Cpu(s) => s,
            Pending::Gpu(pts, st) => {
                let (pts, st) = (pts.wait()?, st.wait()?);
                let mut k = 0;
                for c in contours.iter_mut() {
                    for p in c.points.iter_mut() {
                        *p = (pts[2 * k], pts[2 * k + 1]);
                        k += 1;
                    }
                }
                st.chunks_exact(2)
                    .map(|s| SnakeStatus {
                        iterations: s[0],
                        moved: s[1],
                    })
                    .collect()
            }
        };
        Ok((contours, status))
    }
}

impl Recorder<'_> {
    /// The snakes' external field (`u32`) of the gradients `gv`, `gh` (`i16`) and the squared
    /// distances `dist_sq` (`u32`) to the vertical edges `|gv| > tv`; see [`cpu::field`].
    pub fn snake_field(
        &mut self,
        gv: &DeviceImage,
        gh: &DeviceImage,
        dist_sq: &DeviceImage,
        tv: i32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("gv", gv), ("gh", gh)])?;
        self.check_inputs(PixelFormat::U32, &[("dist_sq", dist_sq)])?;
        if let (Some(g), Some(gy), Some(d)) =
            (gv.cpu::<i16>(), gh.cpu::<i16>(), dist_sq.cpu::<u32>())
        {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::field(g, gy, d, tv))?,
            ));
        }
        crate::image::ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
        crate::image::ensure_same_size("dist_sq", dist_sq.dimensions(), "gv", gv.dimensions())?;
        if tv < 0 {
            return Err(Error::invalid("tv", "threshold must be >= 0"));
        }
        let (w, h) = gv.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U32)?;
        let u = uniforms(w, h, 0, &SnakeParams::default(), [0; 6], tv);
        self.dispatch(
            FIELD,
            &u,
            &[
                (1, gv.buffer().unwrap()),
                (2, dist_sq.buffer().unwrap()),
                (3, out.buffer().unwrap()),
                (8, gh.buffer().unwrap()),
            ],
            linear_groups(h as u64),
        )?;
        Ok(out)
    }

    /// Evolves every contour on a [`Recorder::snake_field`] image in one dispatch (one
    /// workgroup a contour); the result comes back after the submission.
    pub fn snake_evolve(
        &mut self,
        field: &DeviceImage,
        contours: &[Contour],
        p: &SnakeParams,
    ) -> Result<PendingSnakes> {
        self.check_inputs(PixelFormat::U32, &[("field", field)])?;
        if let Some(f) = field.cpu::<u32>() {
            let mut out = contours.to_vec();
            let s = self.ctx.install(|| cpu::evolve(f, &mut out, p))?;
            return Ok(PendingSnakes {
                inner: Pending::Cpu(s),
                contours: out,
            });
        }
        let w8 = cpu::check_contours(contours, p)?;
        if contours.is_empty() {
            return Ok(PendingSnakes {
                inner: Pending::Cpu(Vec::new()),
                contours: Vec::new(),
            });
        }
        let (w, h) = field.dimensions();
        let mut meta = Vec::with_capacity(8 * contours.len());
        let mut pts = Vec::new();
        for c in contours {
            meta.extend_from_slice(&[
                (pts.len() / 2) as i32,
                c.points.len() as i32,
                c.axis_x2,
                c.axis_top,
                c.axis_bottom,
                c.reach,
                0,
                0,
            ]);
            for &(x, y) in &c.points {
                pts.extend_from_slice(&[x, y]);
            }
        }
        let n = contours.len() as u32;
        let meta_buf: DeviceBuffer<i32> = self.upload_slice(&meta)?;
        let pts_buf: DeviceBuffer<i32> = self.upload_slice(&pts)?;
        let st_buf: DeviceBuffer<u32> = self.alloc_slice("snake status (bytes)", 2 * n as usize)?;
        let groups = [n.min(65_535), n.div_ceil(65_535), 1];
        self.dispatch(
            EVOLVE,
            &uniforms(w, h, n, p, w8, 0),
            &[
                (4, field.buffer().unwrap()),
                (5, meta_buf.buffer().unwrap()),
                (6, pts_buf.buffer().unwrap()),
                (7, st_buf.buffer().unwrap()),
            ],
            groups,
        )?;
        Ok(PendingSnakes {
            inner: Pending::Gpu(
                self.readback_slice(&pts_buf)?,
                self.readback_slice(&st_buf)?,
            ),
            contours: contours.to_vec(),
        })
    }

    /// The field of an 8-bit image: Sobel `dx` and `dy` 3x3 (reflect-101), the vertical
    /// edges `|dx| > tv`, their squared distance transform, then [`Recorder::snake_field`].
    pub fn snake_field_of(&mut self, img: &DeviceImage, tv: i32) -> Result<DeviceImage> {
        let gv = self.sobel(img, 1, 0, 3, Border::Reflect101)?;
        let gh = self.sobel(img, 0, 1, 3, Border::Reflect101)?;
        self.snake_field_of_gradients(&gv, &gh, tv)
    }

    /// The field of gradients already on the device (`i16` x and y derivatives): the
    /// vertical edges `|gv| > tv`, their squared distance transform, then
    /// [`Recorder::snake_field`].
    pub fn snake_field_of_gradients(
        &mut self,
        gv: &DeviceImage,
        gh: &DeviceImage,
        tv: i32,
    ) -> Result<DeviceImage> {
        if tv < 0 {
            return Err(Error::invalid("tv", "threshold must be >= 0"));
        }
        let edges = self.threshold_abs(gv, tv)?;
        let d = self.distance_transform(&edges)?;
        self.snake_field(gv, gh, &d, tv)
    }
}

/// The field of host inputs on `ctx` (see [`cpu::field`]).
pub fn field(
    ctx: &Context,
    gv: &Image<i16>,
    gh: &Image<i16>,
    dist_sq: &Image<u32>,
    tv: i32,
) -> Result<Image<u32>> {
    let mut rec = ctx.recorder();
    let (g, gy, d) = (rec.upload(gv)?, rec.upload(gh)?, rec.upload(dist_sq)?);
    let f = rec.snake_field(&g, &gy, &d, tv)?;
    let rb = rec.readback::<u32>(&f)?;
    rec.submit()?;
    rb.wait()
}

/// Evolves `contours` in place on a host field on `ctx`; they are left untouched on error.
pub fn evolve(
    ctx: &Context,
    field: &Image<u32>,
    contours: &mut [Contour],
    p: &SnakeParams,
) -> Result<Vec<SnakeStatus>> {
    let mut rec = ctx.recorder();
    let f = rec.upload(field)?;
    let pending = rec.snake_evolve(&f, contours, p)?;
    rec.submit()?;
    let (out, status) = pending.wait()?;
    contours.clone_from_slice(&out);
    Ok(status)
}

/// Snakes on an 8-bit image's vertical edges (`|gv| > tv`), field and evolution in one
/// submission; `contours` are updated in place (untouched on error).
pub fn snakes_on_edges(
    ctx: &Context,
    img: &Image<u8>,
    tv: i32,
    contours: &mut [Contour],
    p: &SnakeParams,
) -> Result<Vec<SnakeStatus>> {
    let mut rec = ctx.recorder();
    let i = rec.upload(img)?;
    let f = rec.snake_field_of(&i, tv)?;
    let pending = rec.snake_evolve(&f, contours, p)?;
    rec.submit()?;
    let (out, status) = pending.wait()?;
    contours.clone_from_slice(&out);
    Ok(status)
}
