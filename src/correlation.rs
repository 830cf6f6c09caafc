//! Template matching on the GPU: `shaders/correlation.wgsl`, equal to
//! [`vehicle_vision_cpu::correlation`] bit for bit (integer window sums, the normalised
//! scores in Q15 by integer arithmetic with 64-bit values as pairs of `u32`).
//!
//! A batch of templates runs in one submission: templates of one size (and mask use) form a
//! group matched by one dispatch, in one of two layouts ([`MatchLayout`]): one invocation
//! per template and output pixel reading its window from the storage buffer (the direct
//! layout), or one workgroup per template and 8x8 block of output pixels that loads the
//! pixels the block shares into workgroup memory once, chunk by chunk of the template (the
//! tiled layout, the default on hardware GPUs for score maps of at least 8x8). Both give
//! the same integer sums, so the same scores.
//!
//! # Example
//! ```
//! use vehicle_vision::correlation::{match_template, Method};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let img = Image::from_fn(40, 30, |x, y| ((x * 7 + y * 13) % 251) as u8)?;
//! // The template is the patch at (12, 9): the best TM_SQDIFF score (0) is there.
//! let templ = Image::from_fn(8, 6, |x, y| img.get(12 + x, 9 + y).unwrap())?;
//! let scores = match_template(&ctx, &img, &templ, Method::SqDiff, None)?;
//! assert_eq!(scores.get(12, 9), Some(0));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::correlation as cpu;
pub use vehicle_vision_cpu::correlation::{
    find_peaks, Method, Peak, Template, MAX_TEMPLATE_AREA, SCORE_ONE,
};

crate::dispatch::uniform!(
    "correlation",
    /// The uniform of `shaders/correlation.wgsl`.
    Params {
        img_w: u32,
        img_h: u32,
        img_stride: u32,
        tw: u32,
        th: u32,
        t_stride: u32,
        out_w: u32,
        out_h: u32,
        count: u32,
        method: u32,
        masked: u32,
        _pad: u32,
    }
);

const MATCH: Kernel = Kernel {
    family: "correlation",
    entry: "match_group",
};

const MATCH_TILES: Kernel = Kernel {
    family: "correlation",
    entry: "match_tiles",
};

/// The output pixels (8 x 8) of one workgroup of the tiled layout.
const TILE: u64 = 8;

/// How a GPU dispatch of [`Recorder::match_templates_in`] lays out the work. The scores
/// are the same bit for bit in every layout (and equal to the CPU reference's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MatchLayout {
    /// [`MatchLayout::Tiled`] on a hardware GPU where the score map has at least one whole
    /// 8x8 block, else [`MatchLayout::Direct`]: on a software GPU (lavapipe, llvmpipe),
    /// whose workgroup memory is the CPU's and whose barriers cost more than the loads
    /// they save (the tiled layout was 1.6-2.8x slower there on 640x480 frames; see
    /// `benches/correlation.rs`), and for small maps such as a database entry against a
    /// patch of its size, where most of a block would idle.
    #[default]
    Auto,
    /// One invocation per template and output pixel, each reading its whole window from
    /// the storage buffer.
    Direct,
    /// One workgroup per template and 8x8 block of output pixels: for each chunk of at
    /// most 24x24 template pixels, the block's image pixels and the chunk are loaded into
    /// workgroup memory once and every invocation sums its window from there.
    Tiled,
}

impl MatchLayout {
    /// Whether a `ow x oh` score map is matched in the tiled layout, on a hardware GPU or
    /// not (the rule of [`MatchLayout::Auto`]).
    pub fn tiled(self, hardware: bool, ow: u32, oh: u32) -> bool {
        match self {
            MatchLayout::Auto => hardware && ow as u64 >= TILE && oh as u64 >= TILE,
            MatchLayout::Direct => false,
            MatchLayout::Tiled => true,
        }
    }
}

fn pack_u8_rows(imgs: &[&Image<u8>]) -> Vec<u32> {
    let mut words = Vec::new();
    for img in imgs {
        let stride = PixelFormat::U8.stride_words(img.width()) as usize;
        for y in 0..img.height() {
            let row = img.row(y);
            let mut w = vec![0u32; stride];
            for (x, &p) in row.iter().enumerate() {
                w[x / 4] |= (p as u32) << ((x % 4) * 8);
            }
            words.extend(w);
        }
    }
    words
}

impl Recorder<'_> {
    /// Matches every template against `img` (a `u8` device image): one `i32` score map per
    /// template, in order (see [`vehicle_vision_cpu::correlation`] for the scores). All in
    /// this recorder's submission; equal-sized templates share one dispatch.
    pub fn match_templates(
        &mut self,
        img: &DeviceImage,
        templates: &[Template],
        method: Method,
    ) -> Result<Vec<DeviceImage>> {
        self.match_templates_in(img, templates, method, MatchLayout::Auto)
    }

    /// [`Recorder::match_templates`] with the GPU dispatch laid out as `layout` (the CPU
    /// reference has one layout and ignores it). The scores do not depend on it.
    pub fn match_templates_in(
        &mut self,
        img: &DeviceImage,
        templates: &[Template],
        method: Method,
        layout: MatchLayout,
    ) -> Result<Vec<DeviceImage>> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if templates.is_empty() {
            return Err(crate::Error::invalid("templates", "no template given"));
        }
        let (w, h) = img.dimensions();
        for t in templates {
            t.output_size_for(w, h)?;
        }
        if let Some(c) = img.cpu::<u8>() {
            return Ok(self
                .ctx
                .install(|| cpu::match_templates(c, templates, method))?
                .into_iter()
                .map(DeviceImage::from_cpu)
                .collect());
        }
        let hardware = !matches!(self.ctx.adapter_info().kind, crate::DeviceKind::SoftwareGpu);
        let mut out: Vec<Option<DeviceImage>> = vec![None; templates.len()];
        // Groups of equal size and mask use, in first-appearance order.
        let mut groups: Vec<((u32, u32, bool), Vec<usize>)> = Vec::new();
        for (i, t) in templates.iter().enumerate() {
            let key = (t.width(), t.height(), t.mask.is_some());
            match groups.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push(i),
                None => groups.push((key, vec![i])),
            }
        }
        for ((tw, th, masked), idx) in groups {
            let members: Vec<&Template> = idx.iter().map(|&i| &templates[i]).collect();
            let pixels: Vec<&Image<u8>> = members.iter().map(|t| &t.pixels).collect();
            let twords = pack_u8_rows(&pixels);
            let mwords = if masked {
                let masks: Vec<&Image<u8>> =
                    members.iter().map(|t| t.mask.as_ref().unwrap()).collect();
                pack_u8_rows(&masks)
            } else {
                vec![0u32]
            };
            let consts: Vec<u32> = members
                .iter()
                .flat_map(|t| {
                    let b = t.n as u64 * t.t2 as u64 - t.t1 as u64 * t.t1 as u64;
                    [t.n, t.t1, t.t2, b as u32, (b >> 32) as u32, 0, 0, 0]
                })
                .collect();
            let tb = self.upload_slice(&twords)?;
            let mb = self.upload_slice(&mwords)?;
            let cb = self.upload_slice(&consts)?;
            let (ow, oh) = (w - tw + 1, h - th + 1);
            let npix = ow as u64 * oh as u64;
            let k = members.len() as u64;
            let res = self.alloc_words("score maps (words)", npix * k)?;
            let (kernel, groups) = if layout.tiled(hardware, ow, oh) {
                let tiles = (ow as u64).div_ceil(TILE) * (oh as u64).div_ceil(TILE);
                // One workgroup of 64 a tile: the invocation layout of `linear_groups`.
                (MATCH_TILES, linear_groups(tiles * k * 64))
            } else {
                (MATCH, linear_groups(npix * k))
            };
            self.dispatch(
                kernel,
                &Params {
                    img_w: w,
                    img_h: h,
                    img_stride: img.stride_words(),
                    tw,
                    th,
                    t_stride: PixelFormat::U8.stride_words(tw),
                    out_w: ow,
                    out_h: oh,
                    count: k as u32,
                    method: method.opencv_code(),
                    masked: masked as u32,
                    _pad: 0,
                },
                &[
                    (1, img.buffer().unwrap()),
                    (2, tb.buffer().unwrap()),
                    (3, mb.buffer().unwrap()),
                    (4, cb.buffer().unwrap()),
                    (5, &res),
                ],
                groups,
            )?;
            if k == 1 {
                let g = self.gpu().expect("a GPU recorder");
                out[idx[0]] = Some(DeviceImage::from_buffer(ow, oh, PixelFormat::I32, res, g));
            } else {
                // One image per template: copies out of the stacked maps, still on the device.
                for (j, &i) in idx.iter().enumerate() {
                    let one = self.alloc_image(ow, oh, PixelFormat::I32)?;
                    self.copy_words(&res, j as u64 * npix, one.buffer().unwrap(), npix);
                    out[i] = Some(one);
                }
            }
        }
        Ok(out.into_iter().map(|o| o.unwrap()).collect())
    }
}

/// `matchTemplate` of a host image on `ctx` (see [`vehicle_vision_cpu::correlation`]).
pub fn match_template(
    ctx: &Context,
    img: &Image<u8>,
    templ: &Image<u8>,
    method: Method,
    mask: Option<&Image<u8>>,
) -> Result<Image<i32>> {
    let t = Template::new(templ, mask)?;
    Ok(match_templates(ctx, img, &[t], method)?.remove(0))
}

/// Every template against a host image in one submission (see
/// [`Recorder::match_templates`]).
pub fn match_templates(
    ctx: &Context,
    img: &Image<u8>,
    templates: &[Template],
    method: Method,
) -> Result<Vec<Image<i32>>> {
    crate::image::ensure_not_empty("img", img)?;
    if !ctx.is_gpu() {
        return ctx.install(|| cpu::match_templates(img, templates, method));
    }
    let mut rec = ctx.recorder();
    let i = rec.upload(img)?;
    let maps = rec.match_templates(&i, templates, method)?;
    let rbs = maps
        .iter()
        .map(|m| rec.readback::<i32>(m))
        .collect::<Result<Vec<_>>>()?;
    rec.submit()?;
    rbs.into_iter().map(|r| r.wait()).collect()
}

#[cfg(test)]
mod tests {
    use super::MatchLayout;

    #[test]
    fn auto_tiles_only_whole_blocks_on_hardware() {
        assert!(MatchLayout::Auto.tiled(true, 8, 8));
        assert!(MatchLayout::Auto.tiled(true, 617, 449));
        assert!(!MatchLayout::Auto.tiled(true, 7, 500));
        assert!(!MatchLayout::Auto.tiled(true, 500, 1));
        assert!(!MatchLayout::Auto.tiled(false, 617, 449));
        assert!(MatchLayout::Tiled.tiled(false, 1, 1));
        assert!(!MatchLayout::Direct.tiled(true, 617, 449));
    }
}
