//! The report page (issue 15): `study/report.html` is self-contained, in the order the
//! morning reader wants, the same whatever the threads (but for its run date), and renders
//! in a real browser — headless Chromium: not blank, every figure decoded.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::{pipeline, repo};

/// Runs the default study on the sample sessions into `out`; returns the page.
fn run_default(out: &Path, jobs: &str) -> String {
    let r = pipeline(
        &repo(),
        &[
            "run",
            "--out",
            out.to_str().unwrap(),
            "--progress",
            "none",
            "--jobs",
            jobs,
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    std::fs::read_to_string(out.join("study/report.html")).expect("the run writes study/report.html")
}

/// The page without its header line (the one place with the run's date).
fn without_date(page: &str) -> String {
    page.lines()
        .filter(|l| !l.starts_with("<h1>"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_page_is_self_contained_in_order_and_the_same_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let page = run_default(&dir.path().join("a"), "2");
    // the verdict first, provenance last
    let order = [
        "<h2>Verdict</h2>",
        "<h2>Headline</h2>",
        "<h2>Sessions</h2>",
        "<h2>Models</h2>",
        "<h2>Filters</h2>",
        "<h2>Ingest diagnostics</h2>",
        "<h2>Figures</h2>",
        "<h2>Provenance</h2>",
    ];
    let at: Vec<usize> = order
        .iter()
        .map(|h| page.find(h).unwrap_or_else(|| panic!("no {h}")))
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{at:?}");
    assert!(page.contains("4 of 4 session(s) ok"), "verdict");
    assert!(page.contains("calibration health: no warning"));
    // every input with its blake3 (the manifest's)
    let cal = blake3::hash(&std::fs::read(repo().join("sample_sessions/cal.log.zst")).unwrap());
    assert!(page.contains(&cal.to_hex().to_string()), "the calibration log's blake3");
    // no request: no external URL, every image a data URI
    for bad in ["src=\"http", "href=", "@import", "url(", "<script", "<link"] {
        assert!(!page.contains(bad), "the page contains {bad}");
    }
    let images = page.matches("<img ").count();
    let figures = std::fs::read_dir(dir.path().join("a/variants/default/figures"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "svg"))
        .count();
    // the variant's figures and one health trend per validation session
    assert_eq!(images, figures + 3, "{images} images");
    assert_eq!(page.matches("src=\"data:image/svg+xml;base64,").count(), images);
    let again = run_default(&dir.path().join("b"), "1");
    assert_eq!(
        without_date(&page),
        without_date(&again),
        "the page depends on the threads"
    );
    assert_ne!(page, without_date(&page), "the header has the run's date");
}

/// Debian's `chromium` (or another Chromium) on the PATH.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable"]
        .iter()
        .flat_map(|name| std::env::split_paths(&path).map(move |d| d.join(name)))
        .find(|p| p.is_file())
}

/// Runs headless Chromium on `page` with `args` (its own profile in `profile`).
fn headless(browser: &Path, profile: &Path, args: &[&str], page: &Path) -> std::process::Output {
    Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--disable-extensions",
            &format!("--user-data-dir={}", profile.display()),
        ])
        .args(args)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("run chromium")
}

/// A copy of the page with a script that, once loaded, writes into the title how many
/// images there are and which did not decode.
fn with_image_probe(page: &str) -> String {
    let probe = "<script>window.addEventListener('load', () => { const all = [...document.images]; const bad = all.filter(i => !(i.complete && i.naturalWidth > 0)); document.title = 'IMAGES ' + all.length + ' BROKEN ' + bad.length; });</script>";
    page.replace("</body>", &format!("{probe}\n</body>"))
}

/// `(images, broken)` as the browser saw them.
fn probe(browser: &Path, profile: &Path, page: &Path) -> (usize, usize) {
    let o = headless(browser, profile, &["--virtual-time-budget=10000", "--dump-dom"], page);
    let dom = String::from_utf8_lossy(&o.stdout);
    let title = dom
        .split("<title>")
        .nth(1)
        .and_then(|t| t.split("</title>").next())
        .unwrap_or_default()
        .to_string();
    let f: Vec<&str> = title.split(' ').collect();
    assert!(
        f.len() == 4 && f[0] == "IMAGES",
        "the probe did not run: title {title:?}; stderr {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (f[1].parse().unwrap(), f[3].parse().unwrap())
}

#[test]
fn the_page_renders_in_headless_chromium_with_every_figure_decoded() {
    let Some(browser) = chromium() else {
        let required = std::env::var("PIPELINE_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
        assert!(!required, "no Chromium on the PATH and PIPELINE_REQUIRE_BROWSER=1");
        eprintln!(
            "NOTE: SKIPPED the browser test: no chromium on the PATH (.ci/run installs Debian's chromium; PIPELINE_REQUIRE_BROWSER=1 makes this a failure)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let page = run_default(&out, "2");
    let profile = dir.path().join("profile");

    // a screenshot at 1400 px that is not blank: text, tables and figures drawn
    let shot = dir.path().join("shot.png");
    let o = headless(
        &browser,
        &profile,
        &["--window-size=1400,2400", &format!("--screenshot={}", shot.display())],
        &out.join("study/report.html"),
    );
    assert!(shot.is_file(), "no screenshot: {}", String::from_utf8_lossy(&o.stderr));
    let png = tiny_skia::Pixmap::load_png(&shot).expect("a PNG screenshot");
    assert_eq!(png.width(), 1400);
    let pixels = png.pixels();
    let inked = pixels
        .iter()
        .filter(|p| (p.red() as u32 + p.green() as u32 + p.blue() as u32) < 600)
        .count();
    let mut colours: Vec<u32> = pixels
        .iter()
        .map(|p| u32::from_be_bytes([0, p.red(), p.green(), p.blue()]))
        .collect();
    colours.sort_unstable();
    colours.dedup();
    let share = inked as f64 / pixels.len() as f64;
    assert!(share > 0.02, "the screenshot is nearly blank: {share:.4} of it inked");
    assert!(colours.len() > 100, "{} colours: not the page's figures", colours.len());

    // every figure decoded, and the probe itself sees a broken one
    let probed = dir.path().join("probed.html");
    std::fs::write(&probed, with_image_probe(&page)).unwrap();
    let images = page.matches("<img ").count();
    assert_eq!(probe(&browser, &profile, &probed), (images, 0));
    let broken = page.replacen(
        "src=\"data:image/svg+xml;base64,",
        "src=\"data:image/svg+xml;base64,bm90IGFuIFNWRw==",
        1,
    );
    std::fs::write(&probed, with_image_probe(&broken)).unwrap();
    assert_eq!(
        probe(&browser, &profile, &probed),
        (images, 1),
        "the probe misses a broken image"
    );
}

/// A run that lost a session says so first: the verdict counts it and names its file's
/// error; the other sessions' tables are there.
#[test]
fn the_verdict_names_a_failed_session_and_its_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("broken.log"), b"this is not a FASTRAK log\r\n").unwrap();
    crate::util::default_study(
        d,
        "  - {id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}\n  - {id: val_a, role: validation, file: ../sample_sessions/val_a.log.zst}\n  - {id: broken, role: validation, file: broken.log}\n",
        |t| t,
    );
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 4, "{}", r.all());
    let page = std::fs::read_to_string(d.join("out/study/report.html")).unwrap();
    assert!(page.contains("verdict bad"), "the verdict is not marked bad");
    assert!(page.contains("2 of 3 session(s) ok</strong>, 1 failed"), "verdict");
    assert!(
        page.contains("session broken (validation): ingest broken:"),
        "the error is not named"
    );
    assert!(page.contains("<td>val_a</td>"), "the other sessions' tables");
}
