//! The `vv` command line: every subcommand parses and documents itself, image commands write
//! what the library computes, library enums are the flags' values, and bad input is named.
//! Runs on the CPU reference (`--backend cpu`), so it needs no GPU.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use vehicle_vision::cpu;
use vehicle_vision::morphology::{MorphOp, Shape, StructuringElement};
use vehicle_vision::{Border, Image};

fn vv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vv"))
        .args(args)
        .env("RUST_LOG", "off")
        .output()
        .expect("vv runs")
}

fn ok(args: &[&str]) -> String {
    let out = vv(args);
    assert!(
        out.status.success(),
        "vv {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vv-cli-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A textured grey test frame (gradients, a bright bar, a dark square).
fn frame(w: u32, h: u32) -> Image<u8> {
    Image::from_fn(w, h, |x, y| {
        let base = ((x * 7 + y * 3) % 200) as u8;
        if (20..26).contains(&x) {
            250
        } else if (40..52).contains(&x) && (10..22).contains(&y) {
            5
        } else {
            base
        }
    })
    .unwrap()
}

fn save(img: &Image<u8>, dir: &Path, name: &str) -> String {
    let p = dir.join(name);
    img.save(&p).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn every_subcommand_has_help() {
    let top = ok(&["--help"]);
    let groups = ["signs", "vehicles", "pisala"];
    ok(&["mav", "follow", "--help"]);
    ok(&["mav", "eval", "--help"]);
    let mut names = Vec::new();
    // The "Commands:" block lists `name  about`.
    for line in top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
    {
        let Some(name) = line.split_whitespace().next() else {
            break;
        };
        if name != "help" {
            names.push(name.to_string());
        }
    }
    assert!(names.len() >= 20, "{names:?}");
    for n in &names {
        let h = ok(&[n, "--help"]);
        assert!(h.contains("Usage: vv"), "{n}: {h}");
    }
    for g in groups {
        assert!(names.iter().any(|n| n == g), "{g} missing from {names:?}");
        for sub in ["detect", "eval"] {
            ok(&[g, sub, "--help"]);
        }
    }
    ok(&["signs", "db", "--help"]);
}

#[test]
fn morph_writes_what_the_library_computes() {
    let dir = scratch("morph");
    let img = frame(64, 40);
    let input = save(&img, &dir, "in.png");
    let out = dir.join("out.png");
    // `tophat` and `cross` are the library enums' values (MorphOp::TopHat, Shape::Cross).
    ok(&[
        "morph",
        "--op",
        "tophat",
        "--shape",
        "cross",
        "--size",
        "5x3",
        "--backend",
        "cpu",
        &input,
        "-o",
        out.to_str().unwrap(),
    ]);
    let se = StructuringElement {
        shape: Shape::Cross,
        width: 5,
        height: 3,
    };
    let want = cpu::morphology::morphology(&img, MorphOp::TopHat, se, 1).unwrap();
    assert_eq!(Image::<u8>::open(&out).unwrap(), want);
}

#[test]
fn sobel_magnitude_in_every_norm() {
    let dir = scratch("sobel");
    let img = frame(48, 32);
    let input = save(&img, &dir, "in.png");
    let gx = cpu::filter::sobel(&img, 1, 0, 3, Border::Reflect101).unwrap();
    let gy = cpu::filter::sobel(&img, 0, 1, 3, Border::Reflect101).unwrap();
    for (norm, name) in [
        (cpu::filter::Norm::L1, "l1"),
        (cpu::filter::Norm::L2, "l2"),
        (cpu::filter::Norm::L2Squared, "l2-squared"),
    ] {
        let out = dir.join(format!("{name}.png"));
        ok(&[
            "sobel",
            "--magnitude",
            name,
            "--backend",
            "cpu",
            &input,
            "-o",
            out.to_str().unwrap(),
        ]);
        let got = Image::<u8>::open(&out).unwrap();
        let wide: Vec<u32> = match norm {
            cpu::filter::Norm::L2Squared => cpu::filter::magnitude::<u32>(&gx, &gy, norm)
                .unwrap()
                .into_vec(),
            _ => cpu::filter::magnitude::<u16>(&gx, &gy, norm)
                .unwrap()
                .into_vec()
                .into_iter()
                .map(u32::from)
                .collect(),
        };
        let want: Vec<u8> = wide.iter().map(|&v| v.min(255) as u8).collect();
        assert_eq!(got.as_slice(), &want[..], "{name}");
    }
}

#[test]
fn match_finds_a_cropped_template() {
    let dir = scratch("match");
    let img = frame(80, 50);
    let templ = Image::from_fn(12, 9, |x, y| img.get(x + 33, y + 17).unwrap()).unwrap();
    let input = save(&img, &dir, "img.png");
    let t = save(&templ, &dir, "templ.png");
    for method in ["sqdiff", "ccoeff-normed"] {
        let json = ok(&[
            "match",
            "--method",
            method,
            "--max",
            "1",
            "--json",
            "--backend",
            "cpu",
            &input,
            &t,
        ]);
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
        assert_eq!(
            (v[0]["x"].as_u64(), v[0]["y"].as_u64()),
            (Some(33), Some(17)),
            "{method}: {json}"
        );
    }
}

#[test]
fn bad_values_are_named() {
    let out = vv(&["morph", "--op", "nope", "in.png", "-o", "out.png"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--op") && err.contains("tophat"), "{err}");
    let out = vv(&[
        "blur",
        "--backend",
        "cpu",
        "/no/such/file.png",
        "-o",
        "x.png",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("vv: ") && err.contains("/no/such/file.png"),
        "{err}"
    );
    let out = vv(&["vehicles", "eval", "/no/such/kitti", "--backend", "cpu"]);
    assert!(!out.status.success());
}

#[test]
fn lanes_detect_warns_of_a_rendered_departure() {
    use rand::SeedableRng;
    use vehicle_vision::pipelines::lanes::rig::{Drive, Manoeuvre};
    use vehicle_vision::pipelines::lanes::Indicator;
    // The first rig drive with a lane change over a broken line, and its frames from 3 s
    // before the crossing (of the car's side) to 2 s after (the camera's crossing).
    let (drive, event) = (0..50u64)
        .find_map(|seed| {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let d = Drive::random(&mut rng, 30.0, 15.0, 640, 360, 0.9).unwrap();
            let e = d
                .events
                .iter()
                .find(|e| e.kind == Manoeuvre::LaneChange && e.crossing_s > 3.0)
                .copied();
            e.map(|e| (d, e))
        })
        .expect("a drive with a lane change");
    let dir = scratch("lanes-drive");
    let first = ((event.crossing_s - 3.0) * 15.0) as usize;
    let last = (((event.crossing_s + 2.0) * 15.0) as usize).min(drive.frames - 1);
    let files: Vec<String> = (first..=last)
        .map(|i| save(&drive.frame(i).unwrap(), &dir, &format!("f{i:04}.png")))
        .collect();
    let c = drive.camera;
    let (fx, h, yaw) = (
        c.intrinsics.fx.to_string(),
        c.pose.height.to_string(),
        c.pose.yaw.to_degrees().to_string(),
    );
    let side = event.side.name();
    let run = |indicator: &str| -> Vec<serde_json::Value> {
        let mut args = vec![
            "lanes",
            "detect",
            "--backend",
            "cpu",
            "--json",
            "--fps",
            "15",
            "--fx",
            &fx,
            "--height",
            &h,
            "--pitch-deg",
            "6",
            "--yaw-deg",
            &yaw,
            "--indicator",
            indicator,
        ];
        args.extend(files.iter().map(|s| s.as_str()));
        ok(&args)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let off = run("off");
    assert_eq!(off.len(), files.len());
    let warned: Vec<usize> = (0..off.len())
        .filter(|&i| off[i]["departure"]["side"] == side)
        .collect();
    // Warned on the crossing's side at least 0.5 s (7 frames) before it.
    let crossing = (event.crossing_s * 15.0) as usize - first;
    assert!(
        warned.first().is_some_and(|&i| i + 7 <= crossing),
        "warned frames {warned:?}, crossing at frame {crossing}"
    );
    assert!(off.iter().all(|f| f["road_type"].is_string()));
    // A frame mid-change may lack the ego pair; the status says which.
    let ok_frames = off.iter().filter(|f| f["status"] == "ok").count();
    assert!(
        ok_frames * 10 >= off.len() * 9,
        "{ok_frames} of {} ok",
        off.len()
    );
    assert!(off
        .iter()
        .all(|f| ["ok", "no ego lane", "no lane marks"].contains(&f["status"].as_str().unwrap())));
    assert!(off.iter().any(|f| f["lane_change"] == side));
    // With the indicator on that side, silent.
    let ind = if side == "left" { "left" } else { "right" };
    assert!(ind.parse::<Indicator>().is_ok());
    let on = run(ind);
    assert!(on.iter().all(|f| f["departure"].is_null()), "{on:?}");
    // A flat frame: no marks, said so; a frame of another size in the stream: named.
    let flat = save(&Image::filled(640, 360, 110).unwrap(), &dir, "flat.png");
    let small = save(&Image::filled(320, 180, 110).unwrap(), &dir, "small.png");
    let flags = [
        "lanes",
        "detect",
        "--backend",
        "cpu",
        "--json",
        "--fx",
        &fx,
        "--height",
        &h,
        "--pitch-deg",
        "6",
    ];
    let mut args = flags.to_vec();
    args.push(&flat);
    let v: serde_json::Value = serde_json::from_str(ok(&args).trim()).unwrap();
    assert_eq!(v["status"], "no lane marks");
    assert!(v["departure"].is_null() && v["lines"].as_array().unwrap().is_empty());
    args.push(&small);
    let out = vv(&args);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("inputs") && err.contains("small.png"), "{err}");
    // Not an indicator value: named.
    let out = vv(&["lanes", "detect", "--indicator", "up", &files[0]]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--indicator"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

fn fixture(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/motion")
        .join(name)
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn corners_and_flow_print_what_the_library_computes() {
    let (a, b) = (fixture("venus_a.png"), fixture("venus_b.png"));
    let dir = scratch("motion");
    let cj = ok(&["corners", &a, "--json", "--backend", "cpu"]);
    let corners: serde_json::Value = serde_json::from_str(&cj).unwrap();
    let img = Image::<u8>::open(&a).unwrap();
    let want = cpu::corners::good_features(
        &img,
        &cpu::corners::CornerParams::default(),
        &cpu::corners::SelectParams::default(),
    )
    .unwrap();
    let list = corners.as_array().unwrap();
    assert_eq!(list.len(), want.len());
    for (g, w) in list.iter().zip(&want) {
        assert_eq!(g["x"], w.x);
        assert_eq!(g["y"], w.y);
        assert_eq!(g["score"], w.score);
    }
    // The corners' JSON is a points file for `vv flow`: one entry per point, in order.
    let pts = dir.join("pts.json");
    std::fs::write(&pts, &cj).unwrap();
    let fj = ok(&[
        "flow",
        &a,
        &b,
        "--points",
        pts.to_str().unwrap(),
        "--json",
        "--backend",
        "cpu",
    ]);
    let tracks: serde_json::Value = serde_json::from_str(&fj).unwrap();
    let tracks = tracks.as_array().unwrap();
    assert_eq!(tracks.len(), want.len());
    let tracked = tracks.iter().filter(|t| t["status"] == true).count();
    assert!(
        tracked * 10 >= want.len() * 9,
        "{tracked} of {}",
        want.len()
    );
    for (t, w) in tracks.iter().zip(&want) {
        assert_eq!(t["x"].as_f64().unwrap(), w.x as f64);
        assert!(t.get("x2").is_some() && t.get("y2").is_some() && t.get("error").is_some());
    }
    let fund = ok(&["fundamental", &a, &b, "--json", "--backend", "cpu"]);
    let f: serde_json::Value = serde_json::from_str(&fund).unwrap();
    assert_eq!(f["F"].as_array().unwrap().len(), 3);
    assert!(f["inliers"].as_u64().unwrap() * 10 >= f["points"].as_u64().unwrap() * 9);
    let (l, r) = (dir.join("l.png"), dir.join("r.png"));
    let rect = ok(&[
        "rectify",
        &a,
        &b,
        "-o",
        l.to_str().unwrap(),
        r.to_str().unwrap(),
        "--json",
        "--backend",
        "cpu",
    ]);
    let rj: serde_json::Value = serde_json::from_str(&rect).unwrap();
    assert!(rj["vertical_disparity_median_px"].as_f64().unwrap() <= 0.5);
    assert_eq!(
        Image::<u8>::open(&l).unwrap().dimensions(),
        img.dimensions()
    );
}

#[test]
fn motion_commands_name_bad_input() {
    let (a, t) = (fixture("venus_a.png"), fixture("tsukuba_b.png"));
    let dir = scratch("motion-bad");
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"[{"x": 3, "y": null}]"#).unwrap();
    for (args, arg) in [
        (vec!["flow", &a, &t], "next"),
        (
            vec!["flow", &a, &a, "--points", bad.to_str().unwrap()],
            "points",
        ),
        (vec!["corners", &a, "--block", "9"], "block"),
        (vec!["corners", &a, "--quality", "0"], "quality"),
    ] {
        let mut v = args.clone();
        v.extend(["--backend", "cpu"]);
        let out = vv(&v);
        assert!(!out.status.success(), "{v:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&format!("`{arg}`")), "{v:?}: {err}");
    }
    // A flat pair: no corners, so no fundamental matrix (a clear error, not a wrong F).
    let flat = save(&Image::filled(64, 48, 90u8).unwrap(), &dir, "flat.png");
    let out = vv(&["fundamental", &flat, &flat, "--backend", "cpu"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least 8"));
}

#[test]
fn mav_follow_prints_a_json_object_a_frame_and_names_bad_input() {
    use vehicle_vision::pipelines::mav::rig::{sequence, Experiment, RigParams};
    let dir = scratch("mav");
    let frames = sequence(
        Experiment::Ground,
        7,
        0,
        &RigParams {
            frames: 3,
            ..RigParams::default()
        },
    )
    .unwrap();
    let paths: Vec<String> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let p = dir.join(format!("f{i}.png"));
            f.image.save(&p).unwrap();
            p.to_str().unwrap().to_string()
        })
        .collect();
    let draw = dir.join("draw");
    let mut args = vec!["mav", "follow"];
    args.extend(paths.iter().map(|s| s.as_str()));
    args.extend(["--branch", "fused", "--json", "--backend", "cpu"]);
    args.extend(["--draw", draw.to_str().unwrap()]);
    let out = ok(&args);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (v, t) in lines.iter().zip(&frames) {
        for k in [
            "file",
            "line",
            "angle_deg",
            "offset",
            "state",
            "segments",
            "branch",
        ] {
            assert!(v.get(k).is_some(), "{k} missing: {v}");
        }
        assert_eq!(v["branch"], "fused");
        // The orange tape is found, within 5 degrees of the truth.
        let a = v["angle_deg"].as_f64().unwrap();
        let truth = t.truth.unwrap().angle_deg();
        assert!((a - truth).abs() < 5.0, "{v} vs {truth}");
    }
    assert!(draw.join("f0_mav.png").is_file());
    // Both motion methods run and print one object a frame.
    for method in ["floor-parallax", "stereo"] {
        let mut a = vec!["mav", "follow"];
        a.extend(paths.iter().map(|s| s.as_str()));
        a.extend(["--branch", "motion", "--motion-method", method, "--json"]);
        a.extend(["--backend", "cpu"]);
        let out = ok(&a);
        let lines: Vec<serde_json::Value> = out
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3, "{method}: {out}");
        assert!(lines.iter().all(|v| v["branch"] == "motion"), "{out}");
    }
    // The motion branch needs two frames; colours out of range and frames of another size
    // are named.
    let small = save(&frame(64, 48), &dir, "small.png");
    for (args, arg) in [
        (
            vec!["mav", "follow", paths[0].as_str(), "--branch", "motion"],
            "inputs",
        ),
        (
            vec![
                "mav",
                "follow",
                paths[0].as_str(),
                "--colour",
                "0,0,0:200,255,255",
            ],
            "colour",
        ),
        (
            vec![
                "mav",
                "follow",
                paths[0].as_str(),
                small.as_str(),
                "--branch",
                "motion",
            ],
            "inputs",
        ),
    ] {
        let mut v = args.clone();
        v.extend(["--backend", "cpu"]);
        let out = vv(&v);
        assert!(!out.status.success(), "{v:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&format!("`{arg}`")), "{v:?}: {err}");
    }
}

/// One leaf command of `vv` as its `-h` describes it: the words that reach it, its
/// positionals (`variadic` when `...`) and its long flags (with a value or not, the listed
/// possible values).
#[derive(Debug)]
struct Leaf {
    words: Vec<String>,
    positionals: Vec<bool>,
    flags: Vec<Flag>,
    /// The flags its usage line names outside brackets (required ones).
    required: Vec<String>,
}

/// A long flag: its name, how many values it takes, its listed values, its default.
#[derive(Debug)]
struct Flag {
    name: String,
    takes: usize,
    values: Vec<String>,
    default: Option<String>,
}

/// Every leaf of `vv`, read from the help texts.
fn leaves() -> Vec<Leaf> {
    fn section<'a>(help: &'a str, title: &str) -> Vec<&'a str> {
        help.lines()
            .skip_while(|l| !l.starts_with(title))
            .skip(1)
            .take_while(|l| !l.trim().is_empty())
            .collect()
    }
    fn leaf(words: Vec<String>, out: &mut Vec<Leaf>) {
        let args: Vec<&str> = words.iter().map(String::as_str).chain(["-h"]).collect();
        let help = ok(&args);
        let subs: Vec<String> = section(&help, "Commands:")
            .iter()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|n| *n != "help")
            .map(str::to_string)
            .collect();
        for s in &subs {
            let mut w = words.clone();
            w.push(s.clone());
            leaf(w, out);
        }
        // A group that also runs on its own (`vv pedestrians [LEFT] [RIGHT]`) is a leaf too.
        let usage = help.lines().find(|l| l.starts_with("Usage:")).unwrap_or("");
        if !subs.is_empty() && usage.contains("<COMMAND>") {
            return;
        }
        let positionals = section(&help, "Arguments:")
            .iter()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|n| n.starts_with('<') || n.starts_with('['))
            .map(|n| n.ends_with("..."))
            .collect();
        let mut flags = Vec::new();
        for l in section(&help, "Options:") {
            let Some(at) = l.find("--") else { continue };
            let rest = &l[at..];
            let name = rest
                .split_whitespace()
                .next()
                .unwrap()
                .trim_end_matches(',');
            if name == "--help" || name == "--version" {
                continue;
            }
            let takes = rest
                .split_whitespace()
                .skip(1)
                .take_while(|v| v.starts_with('<'))
                .count();
            let bracket = |tag: &str| {
                rest.find(tag).map(|i| {
                    let v = &rest[i + tag.len()..];
                    v[..v.find(']').unwrap_or(v.len())].to_string()
                })
            };
            let values = bracket("[possible values: ")
                .map(|v| v.split(", ").map(str::to_string).collect())
                .unwrap_or_default();
            flags.push(Flag {
                name: name.to_string(),
                takes,
                values,
                default: bracket("[default: "),
            });
        }
        // `Usage: vv morph [OPTIONS] --output <OUTPUT> <INPUT>`: the required flags.
        let required = usage
            .split_whitespace()
            .filter(|w| w.starts_with("--"))
            .map(str::to_string)
            .collect();
        out.push(Leaf {
            words,
            positionals,
            flags,
            required,
        });
    }
    let mut out = Vec::new();
    leaf(Vec::new(), &mut out);
    out.retain(|l| !l.words.is_empty());
    out
}

/// Files a generated command line may name: images good and broken, JSON good and broken,
/// a folder, a missing path.
fn input_pool(dir: &Path) -> Vec<String> {
    let put = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p.to_str().unwrap().to_string()
    };
    let png = save(&frame(64, 48), dir, "frame.png");
    let rgb =
        Image::<[u8; 3]>::from_fn(40, 30, |x, y| [(x * 6) as u8, (y * 8) as u8, 200]).unwrap();
    let rgb_path = dir.join("rgb.png");
    rgb.save(&rgb_path).unwrap();
    let png_bytes = std::fs::read(&png).unwrap();
    vec![
        png.clone(),
        png,
        rgb_path.to_str().unwrap().to_string(),
        save(&frame(1, 1), dir, "one.png"),
        put("truncated.png", &png_bytes[..png_bytes.len() / 2]),
        put("garbage.png", b"\x89PNG\r\n\x1a\nnot really"),
        put("empty.jpg", b""),
        put(
            "camera.json",
            br#"{"fx": 500, "fy": 500, "cx": 32, "cy": 24, "height_m": 1.5, "pitch_deg": 10}"#,
        ),
        put(
            "camera_bad.json",
            br#"{"fx": -1, "fy": 1e400, "cx": "a", "height_m": 0, "pitch_deg": 95}"#,
        ),
        put(
            "camera_nan.json",
            br#"{"fx": 0, "fy": 0, "cx": 0, "cy": 0, "height_m": -1, "pitch_deg": -90}"#,
        ),
        put(
            "points.json",
            br#"[{"x": 10, "y": 12}, {"x": 30.5, "y": 20}]"#,
        ),
        put(
            "points_bad.json",
            br#"[{"x": 1e39, "y": null}, 7, {"x": -5}]"#,
        ),
        put("text.json", b"{{{{ not json"),
        put("labels.csv", b"Filename;ClassId\nx.png;999999999999\n;;;\n"),
        put("gt.txt", b"00000.ppm;1;2;3;4;5\nbroken;line\n"),
        dir.to_str().unwrap().to_string(),
        "/no/such/input.png".to_string(),
        String::new(),
    ]
}

/// A value for a flag: a listed possible value mostly, else by the flag's name an output
/// path, an input file, or a number from the awkward ones (zero, negative, huge, NaN,
/// infinities, not a number). Flags that set an amount of work get small counts.
fn flag_value(rng: &mut impl rand::Rng, flag: &Flag, dir: &Path, inputs: &[String]) -> String {
    use rand::seq::IndexedRandom;
    let name = flag.name.as_str();
    if !flag.values.is_empty() && rng.random_bool(0.85) {
        return flag.values.choose(rng).unwrap().clone();
    }
    if let Some(d) = &flag.default {
        if rng.random_bool(0.4) {
            return d.clone();
        }
    }
    let outputs = [
        "--output", "--out", "--draw", "-o", "--maps", "--csv", "--save",
    ];
    if outputs
        .iter()
        .any(|o| name == *o || name.starts_with("--out") || name.starts_with("--draw"))
    {
        let n: u32 = rng.random();
        return match rng.random_range(0..6) {
            0 => "/no/such/dir/out.png".to_string(),
            1 => dir.to_str().unwrap().to_string(),
            2 => dir
                .join(format!("o{n}.unknownext"))
                .to_str()
                .unwrap()
                .to_string(),
            _ => dir.join(format!("o{n}.png")).to_str().unwrap().to_string(),
        };
    }
    let work = [
        "--drives",
        "--synthetic",
        "--frames",
        "--seconds",
        "--pairs",
        "--limit",
        "--scenes",
        "--generations",
        "--repeat",
        "--runs",
        "--trials",
        "--population",
        "--niches",
    ];
    if work.contains(&name) {
        return ["0", "1", "2", "-1", "nan", "abc", "1e400"]
            .choose(rng)
            .unwrap()
            .to_string();
    }
    if rng.random_bool(0.1) {
        return inputs.choose(rng).unwrap().clone();
    }
    // Numbers that parse (as an unsigned count where they can), then shapes and junk.
    let numbers = [
        "0", "1", "2", "3", "7", "0.5", "255", "256", "65536", "1e300", "-1", "-0.0", "nan", "inf",
        "-inf",
    ];
    let awkward = [
        "4294967296",
        "18446744073709551616",
        "1e400",
        "abc",
        "",
        "3x3",
        "0x0",
        "99999x1",
        "1,2",
        "1,2,3",
        "-1,-2,-3",
        "nan,nan",
        "5,1",
        ",,",
        "left",
    ];
    if rng.random_bool(0.85) {
        numbers.choose(rng).unwrap().to_string()
    } else {
        awkward.choose(rng).unwrap().to_string()
    }
}

/// Commands that may rightly run long on the flags drawn (rig evaluations, benchmarks):
/// killed at the time limit without failing the test.
const LONG: [&str; 4] = ["bench", "pisala eval", "mav eval", "pedestrians eval"];

#[test]
fn generated_command_lines_end_in_a_result_or_an_error() {
    use rand::seq::IndexedRandom;
    use rand::Rng;
    use std::time::{Duration, Instant};
    // VV_SEED replays a run, VV_CLI_CASES sets its length.
    let seed: u64 = std::env::var("VV_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!("cli generated: seed {seed} (replay with VV_SEED={seed})");
    let cases: usize = std::env::var("VV_CLI_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120);
    let mut rng = <rand_pcg::Pcg64 as rand::SeedableRng>::seed_from_u64(seed);
    let leaves = leaves();
    assert!(leaves.len() >= 30, "{} leaves", leaves.len());
    let dir = scratch("generated");
    let inputs = input_pool(&dir);
    let empty = dir.join("no-data");
    let (mut ok_runs, mut errors, mut usage, mut long) = (0, 0, 0, 0);
    for case in 0..cases {
        // Every leaf once in turn, then at random.
        let leaf = if case < leaves.len() {
            &leaves[case]
        } else {
            // The long jobs a fifth as often (each costs its time limit).
            loop {
                let l = leaves.choose(&mut rng).unwrap();
                if !LONG.contains(&l.words.join(" ").as_str()) || rng.random_bool(0.2) {
                    break l;
                }
            }
        };
        let mut args: Vec<String> = leaf.words.clone();
        for &variadic in &leaf.positionals {
            let n = if variadic {
                rng.random_range(0..=3)
            } else {
                usize::from(rng.random_bool(0.9))
            };
            for _ in 0..n {
                args.push(inputs.choose(&mut rng).unwrap().clone());
            }
        }
        for flag in &leaf.flags {
            let required = leaf.required.contains(&flag.name) && rng.random_bool(0.95);
            if !required && !rng.random_bool(0.12) && flag.name != "--backend" {
                continue;
            }
            // One value as `--name=value` (a value may start with '-'); several after it.
            match flag.takes {
                0 => args.push(flag.name.clone()),
                1 => {
                    let v = if flag.name == "--backend" && rng.random_bool(0.9) {
                        "cpu".to_string()
                    } else {
                        flag_value(&mut rng, flag, &dir, &inputs)
                    };
                    args.push(format!("{}={v}", flag.name));
                }
                n => {
                    args.push(flag.name.clone());
                    for _ in 0..n {
                        args.push(flag_value(&mut rng, flag, &dir, &inputs));
                    }
                }
            }
        }
        let words = leaf.words.join(" ");
        let limit = Duration::from_secs(if LONG.contains(&words.as_str()) {
            5
        } else {
            120
        });
        let mut child = Command::new(env!("CARGO_BIN_EXE_vv"))
            .args(&args)
            .current_dir(&dir)
            .env("RUST_LOG", "off")
            .env("VV_DATA_DIR", &empty)
            .env_remove("VV_ALLOW_SOFTWARE_GPU")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("vv runs");
        let start = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break Some(s);
            }
            if start.elapsed() > limit {
                child.kill().ok();
                child.wait().ok();
                break None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).ok();
        let Some(status) = status else {
            assert!(
                LONG.contains(&words.as_str()),
                "case {case}: vv {args:?} ran past {limit:?}"
            );
            long += 1;
            continue;
        };
        assert!(
            !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
            "case {case}: vv {args:?} panicked:\n{err}"
        );
        match status.code() {
            Some(0) => ok_runs += 1,
            Some(1) => {
                assert!(
                    err.lines().any(|l| l.starts_with("vv: ")),
                    "case {case}: vv {args:?}: no error line: {err}"
                );
                errors += 1
            }
            Some(2) => {
                if std::env::var_os("VV_CLI_SHOW").is_some() {
                    eprintln!("usage: {}", err.lines().next().unwrap_or(""));
                }
                usage += 1
            }
            c => panic!("case {case}: vv {args:?} ended with {c:?} ({status}):\n{err}"),
        }
    }
    eprintln!(
        "{cases} command lines over {} leaves: {ok_runs} succeeded, {errors} named an error, {usage} usage errors, {long} long jobs stopped",
        leaves.len()
    );
    // The generator reaches past the argument parser.
    assert!(
        ok_runs + errors >= cases / 4,
        "{ok_runs} ok, {errors} errors of {cases}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
