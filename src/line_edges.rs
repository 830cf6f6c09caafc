//! PISALA's row scan on the GPU: `shaders/line_edges.wgsl`, one invocation a row. Equals
//! [`vehicle_vision_cpu::line_edges`] exactly (integers only; the width table is built on
//! the host and read by both).
//!
//! # Example
//! ```
//! use vehicle_vision::line_edges::{edge_pairs, WidthTable};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A bright band 6 px wide (x = 20..26) on every row; widths 3-10 px accepted.
//! let img = Image::from_fn(48, 8, |x, _| if (20..26).contains(&x) { 180u8 } else { 0 })?;
//! let table = WidthTable::uniform(8, 3 * 16, 10 * 16);
//! let pairs = edge_pairs(&ctx, &img, &table, 30)?;
//! assert_eq!(pairs, vehicle_vision::cpu::line_edges::edge_pairs(&img, &table, 30)?);
//! assert_eq!(pairs.len(), 8); // one pair a row
//! assert!(pairs.iter().all(|p| p.left < p.right));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::line_edges as cpu;
pub use vehicle_vision_cpu::line_edges::{
    decode, EdgePair, WidthTable, MAX_CANDIDATES, SUBPIXEL, WORDS_PER_ROW,
};

crate::dispatch::uniform!(
    "line_edges",
    /// The uniform of `shaders/line_edges.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        floor: u32,
        columns: u32,
    }
);

const SCAN: Kernel = Kernel {
    family: "line_edges",
    entry: "scan",
};

/// A [`WidthTable`] uploaded once (as a `2 x height` `u32` image) and reused across frames.
#[derive(Debug, Clone)]
pub struct DeviceWidthTable {
    table: WidthTable,
    image: DeviceImage,
}

impl DeviceWidthTable {
    /// The host table.
    pub fn table(&self) -> &WidthTable {
        &self.table
    }
}

impl Recorder<'_> {
    /// Uploads a width table for [`Recorder::line_edges`]; upload it once and reuse it for
    /// every frame (on a GPU the copy happens at the context's next submission).
    pub fn upload_width_table(&mut self, table: &WidthTable) -> Result<DeviceWidthTable> {
        let img = table.to_image()?;
        Ok(DeviceWidthTable {
            table: table.clone(),
            image: self.upload(&img)?,
        })
    }

    /// The raw row scan (`u32`, [`WORDS_PER_ROW`] x height) of a background-compensated
    /// `u8` image; see [`vehicle_vision_cpu::line_edges`]. Decode with [`decode`].
    pub fn line_edges(
        &mut self,
        img: &DeviceImage,
        table: &DeviceWidthTable,
        floor: u8,
    ) -> Result<DeviceImage> {
        self.scan_lines(img, table, floor, false)
    }

    /// The raw column scan (`u32`, [`WORDS_PER_ROW`] x width: one line a column) of a
    /// background-compensated `u8` image, each pair checked against the window of the row at
    /// its centre; see [`vehicle_vision_cpu::line_edges`]. Decode with [`decode`] (a pair's
    /// `y` is then its column).
    pub fn line_edges_columns(
        &mut self,
        img: &DeviceImage,
        table: &DeviceWidthTable,
        floor: u8,
    ) -> Result<DeviceImage> {
        self.scan_lines(img, table, floor, true)
    }

    fn scan_lines(
        &mut self,
        img: &DeviceImage,
        table: &DeviceWidthTable,
        floor: u8,
        columns: bool,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        self.check_inputs(PixelFormat::U32, &[("table", &table.image)])?;
        table.table.check(img.height())?;
        if let Some(c) = img.cpu::<u8>() {
            let out = if columns {
                self.ctx
                    .install(|| cpu::line_edges_columns(c, &table.table, floor))?
            } else {
                self.ctx
                    .install(|| cpu::line_edges(c, &table.table, floor))?
            };
            return Ok(DeviceImage::from_cpu(out));
        }
        let (w, h) = img.dimensions();
        let lines = if columns { w } else { h };
        let out = self.alloc_image(WORDS_PER_ROW, lines, PixelFormat::U32)?;
        self.dispatch(
            SCAN,
            &Params {
                width: w,
                height: h,
                stride: img.stride_words(),
                floor: floor as u32,
                columns: columns as u32,
            },
            &[
                (1, img.buffer().unwrap()),
                (2, table.image.buffer().unwrap()),
                (3, out.buffer().unwrap()),
            ],
            linear_groups(lines as u64),
        )?;
        Ok(out)
    }
}

/// The column pairs of a host image on `ctx` (see [`Recorder::line_edges_columns`]).
pub fn column_edge_pairs(
    ctx: &Context,
    img: &Image<u8>,
    table: &WidthTable,
    floor: u8,
) -> Result<Vec<EdgePair>> {
    pairs_on(ctx, img, table, floor, true)
}

/// The edge pairs of a host image on `ctx` (see [`Recorder::line_edges`]).
pub fn edge_pairs(
    ctx: &Context,
    img: &Image<u8>,
    table: &WidthTable,
    floor: u8,
) -> Result<Vec<EdgePair>> {
    pairs_on(ctx, img, table, floor, false)
}

fn pairs_on(
    ctx: &Context,
    img: &Image<u8>,
    table: &WidthTable,
    floor: u8,
    columns: bool,
) -> Result<Vec<EdgePair>> {
    if !ctx.is_gpu() {
        return if columns {
            ctx.install(|| cpu::column_edge_pairs(img, table, floor))
        } else {
            ctx.install(|| cpu::edge_pairs(img, table, floor))
        };
    }
    let mut rec = ctx.recorder();
    let t = rec.upload_width_table(table)?;
    let i = rec.upload(img)?;
    let raw = rec.scan_lines(&i, &t, floor, columns)?;
    let rb = rec.readback::<u32>(&raw)?;
    rec.submit()?;
    decode(&rb.wait()?)
}
