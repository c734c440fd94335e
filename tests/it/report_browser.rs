//! report.html in a real browser: Chromium, headless, renders a campaign's
//! report with a checking script injected into a copy, and reports what it
//! found in the DOM it dumps: every figure loads as an image (each inline
//! SVG serialised and loaded into an `Image`, `naturalWidth > 0`), no table
//! cell, heading, caption or paragraph overflows its box, the page does not
//! overflow the window sideways, and no script error occurred. Without
//! Chromium the test fails under CI (which installs it) and passes with a
//! notice otherwise.

use crate::common::{ci, platoon};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

const EARLY: &str = r#"<script>window.__errors=[];window.addEventListener('error',function(e){window.__errors.push(String(e.message))});</script>"#;

const CHECK: &str = r#"<script>
window.addEventListener('load', async function () {
  const res = {errors: window.__errors, figures: 0, failed_images: [], overflow: [], page_overflow: false, height: document.body.scrollHeight};
  try {
    const loads = [];
    for (const img of document.images) {
      loads.push(img.decode().then(() => img.naturalWidth > 0 ? null : img.src).catch(() => img.src));
    }
    for (const svg of document.querySelectorAll('svg')) {
      res.figures++;
      const b = svg.getBoundingClientRect();
      if (!(b.width > 0 && b.height > 0)) res.failed_images.push('inline svg has no box');
      const url = 'data:image/svg+xml;charset=utf-8,' + encodeURIComponent(new XMLSerializer().serializeToString(svg));
      const im = new Image();
      im.src = url;
      loads.push(im.decode().then(() => im.naturalWidth > 0 ? null : 'svg ' + res.figures + ' has no width').catch(e => 'svg ' + res.figures + ' does not load: ' + e));
    }
    for (const r of await Promise.all(loads)) if (r) res.failed_images.push(r);
    for (const el of document.querySelectorAll('td, th, h1, h2, h3, p, figcaption, code')) {
      if (el.scrollWidth > el.clientWidth + 1 && el.clientWidth > 0)
        res.overflow.push(el.tagName + ' (' + el.scrollWidth + ' > ' + el.clientWidth + '): ' + el.textContent.slice(0, 60));
    }
    res.page_overflow = document.documentElement.scrollWidth > document.documentElement.clientWidth;
  } catch (e) { res.errors.push('check: ' + e); }
  const pre = document.createElement('pre');
  pre.id = 'platoon-check';
  pre.textContent = JSON.stringify(res);
  document.body.appendChild(pre);
});
</script>"#;

/// Renders `html` (a copy of a report, the script injected) in Chromium and
/// returns the checking script's findings.
fn check_in_browser(chrome: &Path, report: &Path, work: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(report).unwrap();
    let html = html
        .replacen("<head>", &format!("<head>{EARLY}"), 1)
        .replacen("</body>", &format!("{CHECK}</body>"), 1);
    let copy = report.with_file_name("report-check.html");
    std::fs::write(&copy, html).unwrap();
    let mut child = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--window-size=1280,900",
            "--virtual-time-budget=20000",
            &format!("--user-data-dir={}", work.join("profile").display()),
            "--dump-dom",
        ])
        .arg(format!("file://{}", copy.canonicalize().unwrap().display()))
        .env("HOME", work)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium starts");
    let start = Instant::now();
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s
    });
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("chromium did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let dom = reader.join().unwrap();
    let tag = "<pre id=\"platoon-check\">";
    let at = dom.find(tag).unwrap_or_else(|| {
        panic!(
            "the checking script did not report; the DOM:\n{}",
            &dom[..dom.len().min(2000)]
        )
    });
    let rest = &dom[at + tag.len()..];
    let text = &rest[..rest.find("</pre>").unwrap()];
    let text = text
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&nbsp;", "\u{a0}")
        .replace("&amp;", "&");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn the_campaign_report_renders_in_chromium_with_every_figure_and_no_overflow() {
    let Some(chrome) = chromium() else {
        if ci() {
            panic!("CI is set but chromium is not installed (.ci/run installs it)");
        }
        eprintln!("report_browser: skipped (no chromium in PATH; set CI to make this a failure)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let o = platoon(&[
        "campaign",
        "run",
        "tests/data/small.toml",
        "--backend",
        "cpu",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let res = check_in_browser(&chrome, &out.join("report.html"), dir.path());
    assert_eq!(res["errors"], serde_json::json!([]), "{res}");
    // success, progress, delays, paired difference, fault parameters
    assert_eq!(res["figures"], 5, "{res}");
    assert_eq!(res["failed_images"], serde_json::json!([]), "{res}");
    assert_eq!(res["overflow"], serde_json::json!([]), "{res}");
    assert_eq!(res["page_overflow"], false, "{res}");
    assert!(res["height"].as_u64().unwrap() > 2000, "{res}");
    // and the checks can fail: cells forced narrower than their text, an image that does not load
    let report = out.join("report.html");
    let html = std::fs::read_to_string(&report)
        .unwrap()
        .replacen(
            "</style>",
            "table{table-layout:fixed;width:200px}</style>",
            1,
        )
        .replacen("</h1>", "</h1><img src=\"missing.png\" alt=\"\">", 1);
    let broken = dir.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::write(broken.join("report.html"), html).unwrap();
    let res = check_in_browser(&chrome, &broken.join("report.html"), dir.path());
    assert!(
        !res["overflow"].as_array().unwrap().is_empty(),
        "an overflowing cell went unnoticed: {res}"
    );
    assert_eq!(
        res["failed_images"].as_array().unwrap().len(),
        1,
        "a missing image went unnoticed: {res}"
    );
}
