//! energy family: the prefix tables and the population energies equal on every backend for
//! tens of thousands of random individuals (valid, invalid, extreme) on random maps and on
//! maps derived from a real KITTI frame; a synthetic vehicle rear scores lower at its box
//! than beside it; bad input is refused or gets the defined invalid energy.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::energy as cpu;
use vehicle_vision::energy::{self as gpu, EnergyMaps, Individual, Weights, INVALID_ENERGY};
use vehicle_vision::{Border, Error, Image};

fn random_maps(rng: &mut rand_pcg::Pcg64, w: u32, h: u32) -> EnergyMaps {
    let mut u8img = || random_image_of(rng, w, h);
    let (gray, gv, gh, dv, dh) = (u8img(), u8img(), u8img(), u8img(), u8img());
    let mut votes = || Image::from_fn(2 * w - 1, h, |_, _| rng.random_range(0..40u32)).unwrap();
    let (sv, sh) = (votes(), votes());
    EnergyMaps {
        gray,
        gv,
        gh,
        dv,
        dh,
        sv,
        sh,
    }
}

/// Maps of a real frame: Sobel strengths, their "distance" complements, vehicle symmetry.
fn real_maps() -> Option<EnergyMaps> {
    let dir = require_data("energy")?;
    let rgb =
        Image::<[u8; 3]>::open_rgb(dir.join("vehicle_kitti_object_mmdet3d/000000.png")).unwrap();
    let full = vehicle_vision::cpu::color::to_gray(&rgb).unwrap();
    // A 400x200 cut keeps the test quick on lavapipe.
    let gray = Image::from_fn(400, 200, |x, y| full.get(x + 400, y + 120).unwrap()).unwrap();
    let sx = vehicle_vision::cpu::filter::sobel(&gray, 1, 0, 3, Border::Reflect101).unwrap();
    let sy = vehicle_vision::cpu::filter::sobel(&gray, 0, 1, 3, Border::Reflect101).unwrap();
    let strength = |s: &Image<i16>| {
        Image::from_vec(
            s.width(),
            s.height(),
            s.as_slice()
                .iter()
                .map(|&v| (v.unsigned_abs() / 4).min(255) as u8)
                .collect(),
        )
        .unwrap()
    };
    let (gv, gh) = (strength(&sx), strength(&sy));
    let inv = |g: &Image<u8>| {
        Image::from_vec(
            g.width(),
            g.height(),
            g.as_slice().iter().map(|&v| 255 - v).collect(),
        )
        .unwrap()
    };
    let (dv, dh) = (inv(&gv), inv(&gh));
    use vehicle_vision::cpu::symmetry::{symmetry_accumulate, EdgeKind, Selection, SymmetryParams};
    let p = |kind| SymmetryParams {
        mode: Selection::Vehicle,
        kind,
        tv: 80,
        th: 80,
        d_min: 4,
        d_max: 120,
    };
    let sv = symmetry_accumulate(&sx, &sy, &p(EdgeKind::Vertical)).unwrap();
    let sh = symmetry_accumulate(&sx, &sy, &p(EdgeKind::Horizontal)).unwrap();
    Some(EnergyMaps {
        gray,
        gv,
        gh,
        dv,
        dh,
        sv,
        sh,
    })
}

fn random_population(rng: &mut rand_pcg::Pcg64, w: u32, h: u32, n: usize) -> Vec<Individual> {
    (0..n)
        .map(|k| {
            if k % 97 == 0 {
                // Extremes and nonsense: must give INVALID_ENERGY, never a panic.
                let v = [i32::MIN, -1, 0, 1, i32::MAX, w as i32, h as i32];
                let mut p = || v[rng.random_range(0..v.len())];
                return Individual {
                    x: p(),
                    y: p(),
                    w: p(),
                    h: p(),
                    t: p(),
                    m: p(),
                    roof: p(),
                };
            }
            let bw = rng.random_range(2..w as i32);
            let bh = rng.random_range(2..h as i32);
            let m = rng.random_range(1..bh);
            Individual {
                x: rng.random_range(-2..w as i32 - bw + 1),
                y: rng.random_range(-2..h as i32 - bh + 1),
                w: bw,
                h: bh,
                t: rng.random_range(0..m.max(1) + 1),
                m,
                roof: rng.random_range(0..bw / 2 + 1),
            }
        })
        .collect()
}

#[test]
fn gpu_equals_cpu_for_many_individuals() {
    let mut rng = rng("energy::parity");
    let weights = Weights {
        k_sim: 1.5,
        k_grad: 0.75,
        k_dist: -0.5,
        k_shadow: 2.0,
        k_contrast: 1.25,
        k_sides: 0.5,
    };
    let mut cases: Vec<(String, EnergyMaps)> = (0..3)
        .map(|_| {
            let (w, h) = (rng.random_range(8..160u32), rng.random_range(8..120u32));
            (format!("random {w}x{h}"), random_maps(&mut rng, w, h))
        })
        .collect();
    if let Some(m) = real_maps() {
        cases.push(("KITTI 000000 cut".into(), m));
    }
    let mut total = 0;
    for (name, maps) in &cases {
        let (w, h) = maps.check().unwrap();
        let pop = random_population(&mut rng, w, h, 12_000);
        let want = cpu::energies(maps, &pop, &weights).unwrap();
        assert!(want.contains(&INVALID_ENERGY) && want.iter().any(|&e| e != INVALID_ENERGY));
        let tables = cpu::Tables::new(maps).unwrap().words();
        for ctx in gpu_contexts() {
            let t = vehicle_vision::energy::energy_tables(ctx, maps).unwrap();
            assert_eq!(
                t.words(ctx).unwrap(),
                tables,
                "{name}: tables on {}",
                ctx.adapter_info()
            );
            let got = t.energies(ctx, &pop, &weights).unwrap();
            for (i, (g, e)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    g,
                    e,
                    "{name}: individual {i} {:?} on {}",
                    pop[i],
                    ctx.adapter_info()
                );
            }
        }
        total += pop.len();
    }
    // A population larger than one image side (the energies come back in rows).
    let maps = &cases[0].1;
    let (w, h) = maps.check().unwrap();
    let pop = random_population(&mut rng, w, h, 40_000);
    let want = cpu::energies(maps, &pop, &weights).unwrap();
    for ctx in gpu_contexts() {
        assert_eq!(
            vehicle_vision::energy::energy_tables(ctx, maps)
                .unwrap()
                .energies(ctx, &pop, &weights)
                .unwrap(),
            want
        );
    }
    total += pop.len();
    eprintln!("energy: {total} individuals equal on every backend");
}

#[test]
fn a_rendered_rear_scores_best_at_its_box() {
    let (w, h) = (120u32, 90u32);
    let car = Individual {
        x: 40,
        y: 30,
        w: 40,
        h: 32,
        t: 10,
        m: 24,
        roof: 6,
    };
    // A bright road, a dark underside under the bumper, strong vertical edges at both sides,
    // horizontal edges at the roof, windshield, bumper and bottom, symmetric votes at the axis.
    let mut maps = EnergyMaps {
        gray: Image::filled(w, h, 170).unwrap(),
        gv: Image::filled(w, h, 5).unwrap(),
        gh: Image::filled(w, h, 5).unwrap(),
        dv: Image::filled(w, h, 0).unwrap(),
        dh: Image::filled(w, h, 0).unwrap(),
        sv: Image::filled(2 * w - 1, h, 0).unwrap(),
        sh: Image::filled(2 * w - 1, h, 0).unwrap(),
    };
    for y in 54..=62 {
        for x in 40..=80 {
            maps.gray.set(x, y, 15);
        }
    }
    for y in 30..=62 {
        for x in [40, 80] {
            maps.gv.set(x, y, 240);
            maps.dv.set(x, y, 255);
        }
        maps.sv.set(120, y, 6);
    }
    for (y, x0, x1) in [(30, 46, 74), (40, 40, 80), (54, 40, 80), (62, 40, 80)] {
        for x in x0..=x1 {
            maps.gh.set(x, y, 230);
            maps.dh.set(x, y, 255);
        }
    }
    let weights = Weights::default();
    let mut pop = vec![car];
    for (dx, dy) in [(-6, 0), (6, 0), (0, -5), (0, 5), (-3, 3)] {
        pop.push(Individual {
            x: car.x + dx,
            y: car.y + dy,
            ..car
        });
    }
    pop.push(Individual { w: 30, ..car });
    for ctx in all_contexts() {
        let e = gpu::energies(ctx, &maps, &pop, &weights).unwrap();
        for (i, &v) in e.iter().enumerate().skip(1) {
            assert!(e[0] < v, "the true box {} vs {:?} {}", e[0], pop[i], v);
        }
        assert!(gpu::to_f64(e[0]) < -2.0, "{}", gpu::to_f64(e[0]));
    }
}

#[test]
fn bad_input_is_refused_or_defined() {
    let mut rng = rng("energy::bad");
    let maps = random_maps(&mut rng, 30, 20);
    let ok = Individual {
        x: 2,
        y: 2,
        w: 10,
        h: 10,
        t: 3,
        m: 6,
        roof: 2,
    };
    for ctx in all_contexts() {
        assert!(matches!(
            gpu::energies(ctx, &maps, &[], &Weights::default()),
            Err(Error::InvalidInput { .. })
        ));
        for bad in [
            Weights {
                k_sim: f64::NAN,
                ..Default::default()
            },
            Weights {
                k_shadow: f64::INFINITY,
                ..Default::default()
            },
            Weights {
                k_grad: 5000.0,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                gpu::energies(ctx, &maps, &[ok], &bad),
                Err(Error::InvalidInput { .. })
            ));
        }
        let zero = Weights {
            k_sim: 0.0,
            k_grad: 0.0,
            k_dist: 0.0,
            k_shadow: 0.0,
            k_contrast: 0.0,
            k_sides: 0.0,
        };
        assert_eq!(gpu::energies(ctx, &maps, &[ok], &zero).unwrap(), vec![0]);
        // h <= m, outside the image, roof too wide: the defined invalid energy.
        let e = gpu::energies(
            ctx,
            &maps,
            &[
                Individual { m: 10, ..ok },
                Individual { x: 25, ..ok },
                Individual { roof: 5, ..ok },
                Individual { t: 0, ..ok },
            ],
            &Weights::default(),
        )
        .unwrap();
        assert!(e.iter().all(|&v| v == INVALID_ENERGY));
        let mut wrong = maps.clone();
        wrong.sv = Image::filled(30, 20, 0).unwrap();
        assert!(matches!(
            gpu::energies(ctx, &wrong, &[ok], &Weights::default()),
            Err(Error::InvalidInput { arg: "sv", .. })
        ));
    }
}

#[test]
fn edge_strength_is_the_same_on_every_backend() {
    let mut rng = rng("energy::strength");
    for _ in 0..10 {
        let (w, h) = (rng.random_range(1..130u32), rng.random_range(1..70u32));
        let s = Image::from_fn(w, h, |_, _| rng.random::<i16>()).unwrap();
        let want = cpu::edge_strength(&s).unwrap();
        // |s| / 4 clamped: i16::MIN and every |s| >= 1020 give 255.
        for (&v, &g) in s.as_slice().iter().zip(want.as_slice()) {
            assert_eq!(g as u32, (v.unsigned_abs() as u32 / 4).min(255));
        }
        for ctx in gpu_contexts() {
            let mut rec = ctx.recorder();
            let d = rec.upload(&s).unwrap();
            let g = rec.edge_strength(&d).unwrap();
            let rb = rec.readback::<u8>(&g).unwrap();
            rec.submit().unwrap();
            assert_same(
                &format!("{w}x{h} on {}", ctx.adapter_info()),
                &rb.wait().unwrap(),
                &want,
            );
        }
    }
}
