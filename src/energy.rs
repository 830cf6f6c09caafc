//! Vehicle-model energies on the GPU: `shaders/energy.wgsl`, equal to
//! [`vehicle_vision_cpu::energy`] bit for bit. The prefix tables are built on the device
//! once a frame ([`Recorder::energy_tables`] from maps already on the device, or
//! [`energy_tables`] from host maps) and stay there; each generation of a search
//! uploads its population and reads back only the energies (two words an individual).
//!
//! # Example
//! ```
//! use vehicle_vision::energy::{energies, EnergyMaps, Individual, Weights, INVALID_ENERGY};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let (w, h) = (40, 30);
//! // A dark underside under a box from (10, 5) to (30, 21), nothing else.
//! let maps = EnergyMaps {
//!     gray: Image::from_fn(w, h, |x, y| if (10..=30).contains(&x) && (17..=21).contains(&y) { 10 } else { 200 })?,
//!     gv: Image::filled(w, h, 0)?,
//!     gh: Image::filled(w, h, 0)?,
//!     dv: Image::filled(w, h, 0)?,
//!     dh: Image::filled(w, h, 0)?,
//!     sv: Image::filled(2 * w - 1, h, 0)?,
//!     sh: Image::filled(2 * w - 1, h, 0)?,
//! };
//! let car = Individual { x: 10, y: 5, w: 20, h: 16, t: 5, m: 12, roof: 3 };
//! let off = Individual { x: 2, ..car };
//! let bad = Individual { m: 16, ..car }; // the bumper must lie above the bottom
//! let e = energies(&ctx, &maps, &[car, off, bad], &Weights::default())?;
//! assert!(e[0] < e[1]);
//! assert_eq!(e[2], INVALID_ENERGY);
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceBuffer, DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, PixelFormat, Result};
use vehicle_vision_cpu::energy as cpu;
pub use vehicle_vision_cpu::energy::{
    edge_strength, to_f64, EnergyMaps, Individual, Tables, Weights, INVALID_ENERGY,
};

crate::dispatch::uniform!(
    "energy",
    /// The uniform of `shaders/energy.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        src_w: u32,
        dst: u32,
        count: u32,
        cgv: u32,
        cdv: u32,
        csv: u32,
        csh: u32,
        rgh: u32,
        rdh: u32,
        ii: u32,
        k0: i32,
        k1: i32,
        k2: i32,
        k3: i32,
        k4: i32,
        k5: i32,
        _pad0: u32,
    }
);

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "energy",
        entry,
    }
}
const COL_U8: Kernel = k("col_prefix_u8");
const COL_U32: Kernel = k("col_prefix_u32");
const ROW: Kernel = k("row_prefix");
const ENERGIES: Kernel = k("energies");
const STRENGTH: Kernel = k("strength");

/// The prefix tables of one frame, on the device (or on the host for the CPU reference).
pub struct DeviceEnergyTables {
    width: u32,
    height: u32,
    offsets: [u32; 7],
    gpu: Option<DeviceBuffer<u32>>,
    cpu: Option<Tables>,
}

impl DeviceEnergyTables {
    /// `(W, H)` of the frame.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The tables' words (see [`Tables::words`]), read back from the device.
    pub fn words(&self, ctx: &Context) -> Result<Vec<u32>> {
        match (&self.gpu, &self.cpu) {
            (_, Some(t)) => Ok(t.words()),
            (Some(b), None) => ctx.download_slice(b),
            (None, None) => unreachable!("tables are built on one side"),
        }
    }

    fn params(&self, count: u32, k: &[i32; 6]) -> Params {
        let o = self.offsets;
        Params {
            width: self.width,
            height: self.height,
            count,
            cgv: o[0],
            cdv: o[1],
            csv: o[2],
            csh: o[3],
            rgh: o[4],
            rdh: o[5],
            ii: o[6],
            k0: k[0],
            k1: k[1],
            k2: k[2],
            k3: k[3],
            k4: k[4],
            k5: k[5],
            ..Default::default()
        }
    }

    /// The energies of `pop` (Q32, [`INVALID_ENERGY`] for individuals outside the model's
    /// bounds), in one submission with one readback.
    pub fn energies(
        &self,
        ctx: &Context,
        pop: &[Individual],
        weights: &Weights,
    ) -> Result<Vec<i64>> {
        if pop.is_empty() {
            return Err(Error::invalid("pop", "the population is empty"));
        }
        let k = weights.to_q16()?;
        if let Some(t) = &self.cpu {
            return Ok(t.energies(pop, &k));
        }
        let tab = self
            .gpu
            .as_ref()
            .ok_or_else(|| Error::invalid("tables", "not built"))?;
        if !ctx.is_gpu() {
            return Err(Error::invalid(
                "ctx",
                "the tables were built on a GPU context",
            ));
        }
        let n = u32::try_from(pop.len()).map_err(|_| Error::TooLarge {
            what: "population (individuals)",
            size: pop.len() as u64,
            limit: u32::MAX as u64,
        })?;
        let mut rec = ctx.recorder();
        let words: Vec<u32> = pop.iter().flat_map(|i| i.words()).collect();
        let pb = rec.upload_slice(&words)?;
        // Two words an individual: the low and high halves of its Q32 energy.
        let out = rec.alloc_slice::<u32>("energies (words)", 2 * pop.len())?;
        rec.dispatch(
            ENERGIES,
            &self.params(n, &k),
            &[
                (4, pb.buffer().unwrap()),
                (5, out.buffer().unwrap()),
                (6, tab.buffer().unwrap()),
            ],
            linear_groups(n as u64),
        )?;
        let rb = rec.readback_slice(&out)?;
        rec.submit()?;
        Ok(rb
            .wait()?
            .chunks_exact(2)
            .map(|p| (p[0] as u64 | ((p[1] as u64) << 32)) as i64)
            .collect())
    }
}

/// The maps of [`EnergyMaps`] as device images (`u8` except `sv`, `sh`: `u32`).
#[derive(Debug, Clone)]
pub struct DeviceEnergyMaps {
    /// The grey frame.
    pub gray: DeviceImage,
    /// Strength of vertical edges.
    pub gv: DeviceImage,
    /// Strength of horizontal edges.
    pub gh: DeviceImage,
    /// Emphasised distance to vertical edges.
    pub dv: DeviceImage,
    /// Emphasised distance to horizontal edges.
    pub dh: DeviceImage,
    /// Symmetry votes of vertical edges, `(2 W - 1) x H`.
    pub sv: DeviceImage,
    /// Symmetry votes of horizontal edges.
    pub sh: DeviceImage,
}

impl Recorder<'_> {
    /// The 8-bit edge strength `min(255, |s| / 4)` of an `i16` Sobel response (see
    /// [`edge_strength`]).
    pub fn edge_strength(&mut self, s: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("s", s)])?;
        if let Some(c) = s.cpu::<i16>() {
            return Ok(DeviceImage::from_cpu(edge_strength(c)?));
        }
        let (w, h) = s.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        // `src_w` carries the words per row of the i16 input.
        let a = Params {
            width: w,
            height: h,
            stride: out.stride_words(),
            src_w: s.stride_words(),
            ..Default::default()
        };
        self.dispatch(
            STRENGTH,
            &a,
            &[(2, s.buffer().unwrap()), (3, out.buffer().unwrap())],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// Records the build of the prefix tables of maps already on the device; the tables
    /// are usable once this recorder is submitted.
    pub fn energy_tables(&mut self, maps: &DeviceEnergyMaps) -> Result<DeviceEnergyTables> {
        let (w, h) = maps.gray.dimensions();
        let u8s = [
            ("gray", &maps.gray),
            ("gv", &maps.gv),
            ("gh", &maps.gh),
            ("dv", &maps.dv),
            ("dh", &maps.dh),
        ];
        self.check_inputs(PixelFormat::U8, &u8s)?;
        self.check_inputs(PixelFormat::U32, &[("sv", &maps.sv), ("sh", &maps.sh)])?;
        for (arg, m) in u8s {
            if m.dimensions() != (w, h) {
                return Err(Error::invalid(arg, format!("is not {w}x{h} as gray")));
            }
        }
        for (arg, m) in [("sv", &maps.sv), ("sh", &maps.sh)] {
            if m.dimensions() != (2 * w - 1, h) {
                return Err(Error::invalid(
                    arg,
                    format!("is not {}x{h} (2 W - 1 axes)", 2 * w - 1),
                ));
            }
        }
        let (wl, hl) = (w as u64, h as u64);
        let sizes = [
            (hl + 1) * wl,
            (hl + 1) * wl,
            (hl + 1) * (2 * wl - 1),
            (hl + 1) * (2 * wl - 1),
            hl * (wl + 1),
            hl * (wl + 1),
            (hl + 1) * (wl + 1),
        ];
        let mut offsets = [0u32; 7];
        let mut total = 0u64;
        for (o, s) in offsets.iter_mut().zip(sizes) {
            *o = u32::try_from(total).map_err(|_| Error::TooLarge {
                what: "energy tables (words)",
                size: total,
                limit: u32::MAX as u64,
            })?;
            total += s;
        }

        if !self.is_gpu() {
            let img = |d: &DeviceImage| d.cpu::<u8>().unwrap().clone();
            let vote = |d: &DeviceImage| d.cpu::<u32>().unwrap().clone();
            let host = EnergyMaps {
                gray: img(&maps.gray),
                gv: img(&maps.gv),
                gh: img(&maps.gh),
                dv: img(&maps.dv),
                dh: img(&maps.dh),
                sv: vote(&maps.sv),
                sh: vote(&maps.sh),
            };
            return Ok(DeviceEnergyTables {
                width: w,
                height: h,
                offsets,
                gpu: None,
                cpu: Some(Tables::new(&host)?),
            });
        }
        let tab = self.alloc_slice::<u32>("energy tables (words)", total as usize)?;
        let tmp = self.alloc_words("row sums of the frame (words)", hl * (wl + 1))?;
        let stride = PixelFormat::U8.stride_words(w);
        let p = |src_w: u32, dst: u32| Params {
            width: w,
            height: h,
            stride,
            src_w,
            dst,
            ..Default::default()
        };
        let buf = |d: &DeviceImage| d.buffer().unwrap().clone();
        for (img, o) in [(&maps.gv, offsets[0]), (&maps.dv, offsets[1])] {
            self.dispatch(
                COL_U8,
                &p(0, o),
                &[(1, &buf(img)), (3, tab.buffer().unwrap())],
                linear_groups(wl),
            )?;
        }
        for (img, o) in [(&maps.sv, offsets[2]), (&maps.sh, offsets[3])] {
            self.dispatch(
                COL_U32,
                &p(2 * w - 1, o),
                &[(2, &buf(img)), (3, tab.buffer().unwrap())],
                linear_groups(2 * wl - 1),
            )?;
        }
        for (img, o) in [(&maps.gh, offsets[4]), (&maps.dh, offsets[5])] {
            self.dispatch(
                ROW,
                &p(0, o),
                &[(1, &buf(img)), (3, tab.buffer().unwrap())],
                linear_groups(hl),
            )?;
        }
        self.dispatch(
            ROW,
            &p(0, 0),
            &[(1, &buf(&maps.gray)), (3, &tmp)],
            linear_groups(hl),
        )?;
        self.dispatch(
            COL_U32,
            &p(w + 1, offsets[6]),
            &[(2, &tmp), (3, tab.buffer().unwrap())],
            linear_groups(wl + 1),
        )?;
        Ok(DeviceEnergyTables {
            width: w,
            height: h,
            offsets,
            gpu: Some(tab),
            cpu: None,
        })
    }
}

/// Builds the prefix tables of host `maps` on `ctx` (one submission on a GPU; the tables
/// stay on the device for [`DeviceEnergyTables::energies`]). Within a submission, use
/// [`Recorder::energy_tables`] on maps already on the device.
pub fn energy_tables(ctx: &Context, maps: &EnergyMaps) -> Result<DeviceEnergyTables> {
    maps.check()?;
    let mut rec = ctx.recorder();
    let dev = DeviceEnergyMaps {
        gray: rec.upload(&maps.gray)?,
        gv: rec.upload(&maps.gv)?,
        gh: rec.upload(&maps.gh)?,
        dv: rec.upload(&maps.dv)?,
        dh: rec.upload(&maps.dh)?,
        sv: rec.upload(&maps.sv)?,
        sh: rec.upload(&maps.sh)?,
    };
    let t = rec.energy_tables(&dev)?;
    rec.submit()?;
    Ok(t)
}

/// The energies of a population over `maps` on `ctx` (tables built, then evaluated).
pub fn energies(
    ctx: &Context,
    maps: &EnergyMaps,
    pop: &[Individual],
    weights: &Weights,
) -> Result<Vec<i64>> {
    if pop.is_empty() {
        return Err(Error::invalid("pop", "the population is empty"));
    }
    weights.to_q16()?;
    if !ctx.is_gpu() {
        return ctx.install(|| cpu::energies(maps, pop, weights));
    }
    energy_tables(ctx, maps)?.energies(ctx, pop, weights)
}
