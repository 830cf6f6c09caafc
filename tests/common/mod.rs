//! The parity harness shared by every integration test: GPU contexts, seeded random inputs,
//! the real images in `../shared/data`, and byte-equality assertions that say where they fail.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::path::PathBuf;
use std::sync::OnceLock;
use vehicle_vision::{Backend, Context, Image, Pixel};

/// True when the environment variable is set to `1`.
pub fn env_flag(name: &str) -> bool {
    std::env::var(name).map(|v| v == "1").unwrap_or(false)
}

fn open(backend: Backend, require: &str) -> Option<Context> {
    match Context::new(backend) {
        Ok(c) => {
            eprintln!("parity: {backend} adapter: {}", c.adapter_info());
            Some(c)
        }
        Err(e) => {
            if env_flag(require) {
                panic!("{require}=1 but no {backend} adapter: {e}");
            }
            eprintln!(
                "parity: SKIPPING the {backend} backend ({e}); set {require}=1 to fail instead"
            );
            None
        }
    }
}

/// The GPU contexts parity runs on: Vulkan and GL where present. With `VV_REQUIRE_GPU=1` a
/// missing Vulkan adapter fails the test, with `VV_REQUIRE_GL=1` a missing GL adapter does.
pub fn gpu_contexts() -> &'static [Context] {
    static CTX: OnceLock<Vec<Context>> = OnceLock::new();
    CTX.get_or_init(|| {
        [
            (Backend::Vulkan, "VV_REQUIRE_GPU"),
            (Backend::Gl, "VV_REQUIRE_GL"),
        ]
        .into_iter()
        .filter_map(|(b, req)| open(b, req))
        .collect()
    })
}

/// Every context under test: the GPU ones, then the CPU reference.
pub fn all_contexts() -> Vec<&'static Context> {
    static CPU: OnceLock<Context> = OnceLock::new();
    let mut v: Vec<&'static Context> = gpu_contexts().iter().collect();
    v.push(CPU.get_or_init(Context::cpu));
    v
}

/// A seeded generator for `test`: the seed comes from `VV_SEED` when set (to replay a
/// failure), else from the clock, and is printed either way.
pub fn rng(test: &str) -> Pcg64 {
    let seed = std::env::var("VV_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0)
        });
    eprintln!("{test}: seed {seed} (replay with VV_SEED={seed})");
    Pcg64::seed_from_u64(seed)
}

/// A random width in 1..=max_w: small, odd and not-a-multiple-of-4 widths are frequent.
pub fn random_side(rng: &mut Pcg64, max: u32) -> u32 {
    match rng.random_range(0..4) {
        0 => rng.random_range(1..=8.min(max)),
        1 => rng.random_range(1..=64.min(max)),
        _ => rng.random_range(1..=max),
    }
}

/// A random u8 image up to `max_w` wide with at most `max_area` pixels, of a random kind:
/// noise, smooth gradients, blocks, sparse dots, or constant.
pub fn random_image(rng: &mut Pcg64, max_w: u32, max_area: u32) -> Image<u8> {
    let w = random_side(rng, max_w);
    let h = random_side(rng, (max_area / w).clamp(1, max_w));
    random_image_of(rng, w, h)
}

/// A random u8 image of a given size (see [`random_image`]).
pub fn random_image_of(rng: &mut Pcg64, w: u32, h: u32) -> Image<u8> {
    let kind = rng.random_range(0..5);
    let (a, b, c) = (
        rng.random_range(1..9u32),
        rng.random_range(1..9u32),
        rng.random::<u8>(),
    );
    let block = rng.random_range(1..40u32);
    let mut noise = Pcg64::seed_from_u64(rng.random());
    Image::from_fn(w, h, |x, y| match kind {
        0 => noise.random(),
        1 => ((x * a + y * b) as u8).wrapping_add(noise.random_range(0..8)),
        2 => {
            if ((x / block) + (y / block)) % 2 == 0 {
                c
            } else {
                c.wrapping_add(97)
            }
        }
        3 => {
            if noise.random_ratio(1, 50) {
                noise.random()
            } else {
                c
            }
        }
        _ => c,
    })
    .unwrap()
}

/// Asserts byte equality, naming the first differing pixel and both values.
#[track_caller]
pub fn assert_same<T: Pixel>(label: &str, got: &Image<T>, want: &Image<T>) {
    assert_eq!(
        got.dimensions(),
        want.dimensions(),
        "{label}: size {:?} != reference {:?}",
        got.dimensions(),
        want.dimensions()
    );
    if let Some((x, y, g, w)) = got.first_difference(want) {
        let n = got
            .as_slice()
            .iter()
            .zip(want.as_slice())
            .filter(|(a, b)| a != b)
            .count();
        panic!(
            "{label}: {}x{} image differs from the reference at ({x}, {y}): got {g:?}, want {w:?} \
             ({n} pixels differ)",
            got.width(),
            got.height()
        );
    }
}

/// The data folder: `VV_DATA_DIR`, else `../shared/data` beside the repository.
pub fn data_dir() -> PathBuf {
    std::env::var_os("VV_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// The data folder if present. Missing data fails with `VV_REQUIRE_DATA=1`, else the caller
/// skips with a message.
pub fn require_data(test: &str) -> Option<PathBuf> {
    let d = data_dir();
    if d.join("MANIFEST.md").is_file() {
        return Some(d);
    }
    if env_flag("VV_REQUIRE_DATA") {
        panic!("VV_REQUIRE_DATA=1 but no data at {}", d.display());
    }
    eprintln!(
        "{test}: SKIPPED, no data at {} (set VV_DATA_DIR)",
        d.display()
    );
    None
}

fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, out);
        } else if matches!(
            p.extension()
                .and_then(|e| e.to_str())
                .map(|e| e.to_ascii_lowercase())
                .as_deref(),
            Some("png" | "jpg" | "jpeg" | "pgm" | "ppm")
        ) {
            out.push(p);
        }
    }
}

/// Images of each data set (top-level folder) the parity tests take by default: the data
/// folder holds about 900 images (300 GTSDB frames of 1360x800 alone), and every GPU parity
/// test over all of them on lavapipe took CI past its time budget. `VV_REAL_IMAGES=N` sets
/// the number a set, `VV_REAL_IMAGES=all` takes every image (a long run).
pub const REAL_IMAGES_PER_SET: usize = 16;

/// At most `per_set` paths of each top-level folder under `dir`, evenly spaced in sorted
/// order (so every set is represented and the choice is the same on every machine).
pub fn sample_per_set(dir: &std::path::Path, paths: Vec<PathBuf>, per_set: usize) -> Vec<PathBuf> {
    let mut sets: Vec<(PathBuf, Vec<PathBuf>)> = Vec::new();
    for p in paths {
        let set = p
            .strip_prefix(dir)
            .ok()
            .and_then(|r| r.components().next())
            .map(|c| PathBuf::from(c.as_os_str()))
            .unwrap_or_default();
        match sets.last_mut() {
            Some((s, v)) if *s == set => v.push(p),
            _ => sets.push((set, vec![p])),
        }
    }
    sets.into_iter()
        .flat_map(|(_, v)| {
            let n = v.len();
            let k = n.min(per_set);
            (0..k)
                .map(move |i| v[i * n / k].clone())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The images a set of [`real_images`] and [`real_rgb_images`]: `VV_REAL_IMAGES` or
/// [`REAL_IMAGES_PER_SET`].
pub fn real_images_per_set() -> usize {
    match std::env::var("VV_REAL_IMAGES").ok().as_deref() {
        None | Some("") => REAL_IMAGES_PER_SET,
        Some("all") | Some("0") => usize::MAX,
        Some(n) => n
            .parse()
            .unwrap_or_else(|_| panic!("VV_REAL_IMAGES={n}: expected a count or `all`")),
    }
}

/// Images of the data folder converted to luma, with their paths relative to the folder
/// (empty when the data is missing and not required): [`REAL_IMAGES_PER_SET`] of each set
/// unless `VV_REAL_IMAGES` says otherwise. Decoded once per test binary.
pub fn real_images(test: &str) -> &'static [(String, Image<u8>)] {
    static IMAGES: OnceLock<Vec<(String, Image<u8>)>> = OnceLock::new();
    let Some(dir) = require_data(test) else {
        return &[];
    };
    IMAGES.get_or_init(|| {
        let mut paths = Vec::new();
        walk(&dir, &mut paths);
        let paths = sample_per_set(&dir, paths, real_images_per_set());
        let imgs: Vec<(String, Image<u8>)> = paths
            .iter()
            .map(|p| {
                let img = Image::<u8>::open(p).unwrap_or_else(|e| panic!("{e}"));
                (p.strip_prefix(&dir).unwrap().display().to_string(), img)
            })
            .collect();
        assert!(!imgs.is_empty(), "no images under {}", dir.display());
        imgs
    })
}

/// The folder of a family's OpenCV fixtures.
pub fn fixture_dir(family: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(family)
}

/// The rows of a family's `cases.tsv` (comments and blank lines skipped), split on tabs.
pub fn fixture_cases(family: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(fixture_dir(family).join("cases.tsv"))
        .unwrap_or_else(|e| panic!("{family} fixtures: {e}"));
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.split('\t').map(str::to_string).collect())
        .collect()
}

/// An 8-bit grey fixture image.
pub fn fixture_u8(family: &str, file: &str) -> Image<u8> {
    let img = image::open(fixture_dir(family).join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    Image::from(&img.to_luma8())
}

/// An RGB fixture image.
pub fn fixture_rgb(family: &str, file: &str) -> Image<[u8; 3]> {
    let img = image::open(fixture_dir(family).join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    Image::from(&img.to_rgb8())
}

/// A 16-bit fixture holding `i16` two's-complement bits.
pub fn fixture_i16(family: &str, file: &str) -> Image<i16> {
    let img = image::open(fixture_dir(family).join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    let g = img.to_luma16();
    Image::from_vec(
        g.width(),
        g.height(),
        g.as_raw().iter().map(|&v| v as i16).collect(),
    )
    .unwrap()
}

/// Image `index` of a stack of equally sized images laid top to bottom.
pub fn unstack<T: Pixel>(stack: &Image<T>, index: u32, width: u32, height: u32) -> Image<T> {
    Image::from_fn(width, height, |x, y| {
        stack.get(x, y + index * height).unwrap()
    })
    .unwrap()
}

/// The images of [`real_images`] as RGB (grey files expanded), decoded once per test binary.
pub fn real_rgb_images(test: &str) -> &'static [(String, Image<[u8; 3]>)] {
    static IMAGES: OnceLock<Vec<(String, Image<[u8; 3]>)>> = OnceLock::new();
    let Some(dir) = require_data(test) else {
        return &[];
    };
    IMAGES.get_or_init(|| {
        let mut paths = Vec::new();
        walk(&dir, &mut paths);
        sample_per_set(&dir, paths, real_images_per_set())
            .iter()
            .map(|p| {
                let img = Image::<[u8; 3]>::open_rgb(p).unwrap_or_else(|e| panic!("{e}"));
                (p.strip_prefix(&dir).unwrap().display().to_string(), img)
            })
            .collect()
    })
}

/// A random RGB image up to `max_w` wide with at most `max_area` pixels: noise, smooth
/// colour ramps, saturated blocks, or grey.
pub fn random_rgb(rng: &mut Pcg64, max_w: u32, max_area: u32) -> Image<[u8; 3]> {
    let w = random_side(rng, max_w);
    let h = random_side(rng, (max_area / w).clamp(1, max_w));
    let kind = rng.random_range(0..4);
    let (a, b) = (rng.random_range(1..9u32), rng.random_range(1..9u32));
    let mut noise = Pcg64::seed_from_u64(rng.random());
    Image::from_fn(w, h, |x, y| match kind {
        0 => [noise.random(), noise.random(), noise.random()],
        1 => [(x * a) as u8, (y * b) as u8, ((x + y) * 3) as u8],
        2 => {
            let c = ((x / 7 + y / 5) % 6) as u8;
            [c * 51, 255 - c * 40, (c * 97) % 255]
        }
        _ => {
            let g: u8 = noise.random();
            [g, g.saturating_add(noise.random_range(0..4)), g]
        }
    })
    .unwrap()
}
