//! Every `shaders/*.wgsl` parses and validates with naga (no GPU needed), is embedded in the
//! crate, and forms a kernel family of five files.

use std::path::Path;
use vehicle_vision::shaders;

fn shader_files() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| {
            (
                p.file_stem().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn every_shader_validates_with_naga() {
    let files = shader_files();
    assert!(!files.is_empty());
    for (family, src) in &files {
        shaders::validate(family, src).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn every_shader_file_is_embedded_and_up_to_date() {
    let files = shader_files();
    assert_eq!(
        files.len(),
        shaders::SOURCES.len(),
        "embedded list differs from shaders/"
    );
    for (family, src) in &files {
        let embedded = shaders::SOURCES.iter().find(|(n, _)| n == family);
        assert_eq!(
            embedded.map(|e| e.1),
            Some(src.as_str()),
            "shaders/{family}.wgsl is not embedded as `{family}`"
        );
        assert_eq!(
            shaders::source(family),
            Some(shaders::expand(src).unwrap()),
            "{family}: the embedded source expands"
        );
    }
    // Every shared file is embedded and up to date.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders/shared");
    let mut names = Vec::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&p).unwrap();
        let embedded = shaders::SHARED.iter().find(|(n, _)| *n == name);
        assert_eq!(
            embedded.map(|e| e.1),
            Some(text.as_str()),
            "shared/{name}.wgsl"
        );
        names.push(name);
    }
    assert_eq!(names.len(), shaders::SHARED.len());
}

#[test]
fn imports_expand_once_and_unknown_ones_are_named() {
    let once = shaders::expand("#import dispatch\nfn a() {}\n#import dispatch\n").unwrap();
    assert_eq!(once.matches("fn linear(").count(), 1, "{once}");
    assert!(once.contains("fn a() {}"));
    let e = shaders::expand("#import nothing_here\n").unwrap_err();
    assert!(e.contains("nothing_here"), "{e}");
    // Each helper exists once in the sources: the families import it.
    for (family, src) in shader_files() {
        let exp = shaders::source(&family).unwrap();
        for helper in [
            "fn linear(",
            "fn mul32(",
            "fn add64(",
            "fn sub64(",
            "fn find(",
            "fn unite(",
        ] {
            assert!(
                !src.contains(helper),
                "{family}.wgsl defines `{helper}` itself instead of importing it"
            );
            assert!(exp.matches(helper).count() <= 1, "{family}: {helper}");
        }
    }
}

#[test]
fn a_broken_shader_is_reported_with_its_line() {
    let err = shaders::validate("broken", "fn f() -> u32 { return 1.5; }").unwrap_err();
    assert!(err.contains("broken.wgsl"), "{err}");
}

#[test]
fn every_family_has_its_five_files() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (family, _) in shader_files() {
        for f in [
            format!("src/{family}.rs"),
            format!("cpu-reference/src/{family}.rs"),
            format!("tests/{family}.rs"),
            format!("benches/{family}.rs"),
        ] {
            assert!(root.join(&f).is_file(), "family `{family}` lacks {f}");
        }
    }
}

#[test]
fn every_family_s_uniform_struct_matches_its_shader() {
    let host = shaders::host_uniform_layouts();
    let families: Vec<&str> = shaders::SOURCES.iter().map(|(f, _)| *f).collect();
    let mut named: Vec<&str> = host.iter().map(|l| l.family.as_str()).collect();
    named.sort();
    assert_eq!(named, families, "one host uniform struct a family");
    for h in &host {
        let s = shaders::shader_uniform_layout(&h.family).unwrap_or_else(|e| panic!("{e}"));
        for (a, b) in h.fields.iter().zip(&s.fields) {
            assert_eq!(a, b, "{}: host field against shader field", h.family);
        }
        assert_eq!(h.fields.len(), s.fields.len(), "{}: field count", h.family);
        assert_eq!(h.size, s.size, "{}: struct size, bytes", h.family);
    }
    // The check can fail: a shader struct with a field more, or one renamed, differs.
    let canny = host.iter().find(|l| l.family == "canny").unwrap();
    let src = shaders::source("canny").unwrap();
    for (from, to) in [
        ("    low: i32,", "    low: i32,\n    extra: u32,"),
        ("high", "hi"),
    ] {
        let changed = src.replace(from, to);
        let l = shaders::uniform_layout_of("canny", &changed).unwrap();
        assert_ne!(&l, canny, "{to}");
    }
    assert_eq!(&shaders::uniform_layout_of("canny", &src).unwrap(), canny);
}
