//! The CPU reference on several threads: the same bytes for any thread count, a context
//! shared by threads, and the thread-count argument checked.

mod common;

use common::{random_image_of, rng};
use rand::Rng;
use vehicle_vision::cpu::correlation::{Method, Template};
use vehicle_vision::cpu::lane_marks::MarkParams;
use vehicle_vision::cpu::line_edges::WidthTable;
use vehicle_vision::cpu::morphology::{BackgroundParams, StructuringElement};
use vehicle_vision::cpu::stereo::StereoBmParams;
use vehicle_vision::{
    canny, color, correlation, distance, filter, lane_marks, line_edges, morphology, remap, stereo,
    Backend, Border, Context, Error, Image, Result,
};

/// Every parallel CPU kernel on `img` (and an RGB image made from it), outputs as bytes.
fn run_all(ctx: &Context, img: &Image<u8>) -> Result<Vec<(&'static str, Vec<u8>)>> {
    fn bytes<T: bytemuck::Pod>(v: &[T]) -> Vec<u8> {
        bytemuck::cast_slice(v).to_vec()
    }
    let (w, h) = img.dimensions();
    let rgb = Image::<[u8; 3]>::from_fn(w, h, |x, y| {
        let v = img.get(x, y).unwrap();
        [v, v.wrapping_mul(3), v ^ (x as u8)]
    })?;
    let right = Image::from_fn(w, h, |x, y| img.get(x.saturating_sub(5), y).unwrap())?;
    let mut out = vec![
        (
            "gaussian 5",
            bytes(filter::gaussian_blur(ctx, img, 5, 0.0)?.as_slice()),
        ),
        (
            "gaussian 7 s2",
            bytes(filter::gaussian_blur(ctx, img, 7, 2.0)?.as_slice()),
        ),
        ("pyr_down", bytes(filter::pyr_down(ctx, img)?.as_slice())),
        (
            "sobel dx",
            bytes(filter::sobel(ctx, img, 1, 0, 3, Border::Reflect101)?.as_slice()),
        ),
        (
            "sobel dyy",
            bytes(filter::sobel(ctx, img, 0, 2, 3, Border::Replicate)?.as_slice()),
        ),
        (
            "canny l1",
            bytes(canny::canny(ctx, img, 30.0, 90.0, false)?.as_slice()),
        ),
        (
            "canny l2",
            bytes(canny::canny(ctx, img, 30.0, 90.0, true)?.as_slice()),
        ),
        ("hsv", bytes(color::to_hsv(ctx, &rgb)?.as_slice())),
        ("gray", bytes(color::to_gray(ctx, &rgb)?.as_slice())),
        (
            "erode 3",
            bytes(morphology::erode(ctx, img, StructuringElement::rect(3, 3), 1)?.as_slice()),
        ),
        (
            "dilate 21",
            bytes(morphology::dilate(ctx, img, StructuringElement::rect(21, 21), 1)?.as_slice()),
        ),
        (
            "erode cross 5",
            bytes(morphology::erode(ctx, img, StructuringElement::cross(5, 5), 2)?.as_slice()),
        ),
        (
            "background",
            bytes(
                morphology::background_compensation(ctx, img, &BackgroundParams::default())?
                    .as_slice(),
            ),
        ),
        (
            "stereo",
            bytes(stereo::stereo_bm(ctx, img, &right, &StereoBmParams::default())?.as_slice()),
        ),
        (
            "distance",
            bytes(
                distance::distance_transform(ctx, &canny::canny(ctx, img, 30.0, 90.0, false)?)?
                    .as_slice(),
            ),
        ),
        (
            "warp",
            bytes(
                remap::warp_perspective(
                    ctx,
                    img,
                    glam::DMat3::from_cols_array(&[0.9, 0.05, 0.0, -0.1, 1.1, 0.0, 7.0, -3.0, 1.0]),
                    w,
                    h,
                    vehicle_vision::cpu::remap::RemapBorder::default(),
                )?
                .as_slice(),
            ),
        ),
        (
            "lane marks",
            bytes(
                lane_marks::lane_marks(
                    ctx,
                    img,
                    &MarkParams {
                        threshold: 40,
                        min_width: 2,
                        max_width: 12,
                    },
                )?
                .as_slice(),
            ),
        ),
    ];
    let pairs = line_edges::edge_pairs(ctx, img, &WidthTable::uniform(h, 2, 20), 30)?;
    out.push((
        "edge pairs",
        pairs
            .iter()
            .flat_map(|p| format!("{p:?}").into_bytes())
            .collect(),
    ));
    let small = Template::new(&Image::from_fn(9, 7, |x, y| (x * 20 + y * 9) as u8)?, None)?;
    let large = Template::new(&Image::from_fn(60, 40, |x, y| (x * y) as u8)?, None)?;
    for (i, m) in correlation::match_templates(ctx, img, &[small, large], Method::CCoeffNormed)?
        .iter()
        .enumerate()
    {
        out.push((["match small", "match large"][i], bytes(m.as_slice())));
    }
    use vehicle_vision::corners::{good_features, CornerParams, SelectParams};
    let corners = good_features(ctx, img, &CornerParams::default(), &SelectParams::default())?;
    out.push(("corners", format!("{corners:?}").into_bytes()));
    let shifted = Image::from_fn(w, h, |x, y| img.get(x.saturating_sub(2), y).unwrap())?;
    let pts: Vec<[f32; 2]> = corners.iter().map(|c| [c.x as f32, c.y as f32]).collect();
    let p = vehicle_vision::flow::FlowParams::default();
    let tracks = vehicle_vision::flow::track_raw(
        ctx,
        img,
        &shifted,
        &pts,
        &p,
        vehicle_vision::flow::TrackKernel::Auto,
    )?;
    out.push(("flow", format!("{tracks:?}").into_bytes()));
    Ok(out)
}

#[test]
fn the_same_bytes_for_1_2_and_7_threads() {
    // Small bands, so that every kernel splits its rows, and differently for 2 and 7 threads
    // (the default keeps light kernels on frames this small on one thread).
    vehicle_vision::cpu::par::set_min_band_work(4096);
    let mut r = rng("threads_same_bytes");
    let ctxs: Vec<Context> = [1, 2, 7]
        .iter()
        .map(|&n| Context::with_threads(Backend::Cpu, n).unwrap())
        .collect();
    assert_eq!(
        ctxs.iter().map(Context::threads).collect::<Vec<_>>(),
        [1, 2, 7]
    );
    // Sizes large enough that every count splits the rows into several bands, and odd ones.
    let mut sizes = vec![(640, 480), (333, 257), (97, 61)];
    for _ in 0..2 {
        sizes.push((r.random_range(200..720), r.random_range(150..520)));
    }
    let mut imgs: Vec<(String, Image<u8>)> = sizes
        .iter()
        .map(|&(w, h)| (format!("random {w}x{h}"), random_image_of(&mut r, w, h)))
        .collect();
    if let Some((name, img)) = common::real_images("threads_same_bytes").first() {
        imgs.push((name.clone(), img.clone()));
    }
    for (name, img) in &imgs {
        let want = run_all(&ctxs[0], img).unwrap();
        for ctx in &ctxs[1..] {
            let got = run_all(ctx, img).unwrap();
            for ((kernel, a), (_, b)) in want.iter().zip(&got) {
                assert!(
                    a == b,
                    "{kernel} on {name}: {} threads differ from 1",
                    ctx.threads()
                );
            }
        }
    }
}

#[test]
fn one_context_serves_four_threads_at_once() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Context>();
    let mut r = rng("threads_shared_context");
    let img = random_image_of(&mut r, 400, 300);
    let cpu = Context::with_threads(Backend::Cpu, 3).unwrap();
    // The CPU reference, and the first GPU context the tests run on (where there is one).
    for ctx in std::iter::once(&cpu).chain(common::gpu_contexts().iter().take(1)) {
        let alone = run_all(ctx, &img).unwrap();
        type Job = fn(&Context, &Image<u8>) -> Result<Vec<u8>>;
        let jobs: [Job; 4] = [
            |c, i| Ok(filter::gaussian_blur(c, i, 5, 0.0)?.into_vec()),
            |c, i| Ok(canny::canny(c, i, 30.0, 90.0, true)?.into_vec()),
            |c, i| {
                morphology::background_compensation(c, i, &BackgroundParams::default())
                    .map(Image::into_vec)
            },
            |c, i| {
                Ok(bytemuck::cast_slice(
                    filter::sobel(c, i, 1, 0, 3, Border::Reflect101)?.as_slice(),
                )
                .to_vec())
            },
        ];
        let names = ["gaussian 5", "canny l2", "background", "sobel dx"];
        let together: Vec<Vec<Vec<u8>>> = std::thread::scope(|s| {
            let hs: Vec<_> = jobs
                .iter()
                .map(|job| {
                    let (ctx, img) = (ctx, &img);
                    s.spawn(move || (0..3).map(|_| job(ctx, img).unwrap()).collect())
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (name, runs) in names.iter().zip(&together) {
            let want = &alone.iter().find(|(k, _)| k == name).unwrap().1;
            for run in runs {
                assert!(
                    run == want,
                    "{name} on {} from 4 threads",
                    ctx.adapter_info()
                );
            }
        }
    }
}

#[test]
fn a_thread_count_of_zero_is_refused() {
    for b in [Backend::Cpu, Backend::Auto] {
        match Context::with_threads(b, 0) {
            Err(Error::InvalidInput { arg, .. }) => assert_eq!(arg, "threads"),
            other => panic!("{b}: {other:?}"),
        }
    }
    assert!(Context::with_threads(Backend::Cpu, 1).is_ok());
}
