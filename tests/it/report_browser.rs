//! report.html in a real browser: Chromium, headless, renders a campaign's
//! report with a checking script injected into a copy, and reports what it
//! found in the DOM it dumps: the page's height as it opens (its `<details>`
//! folded), then, every `<details>` opened: every figure loads as an image
//! (each inline SVG serialised and loaded into an `Image`, `naturalWidth >
//! 0`), no table cell, heading, caption or paragraph overflows its box, no
//! table (or its box) scrolls sideways (a cut-off column), the page does not
//! overflow the window sideways, every link of the table of contents has
//! its target, each sweep point's section is labelled with its point and
//! every caption and figure in it names that point and no other, and no
//! script error occurred. Without Chromium the test fails under CI (which
//! installs it) and passes with a notice otherwise.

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
  const res = {errors: window.__errors, figures: 0, failed_images: [], overflow: [], scrolled: [], dead_links: [], points: [], wrong_point: [], page_overflow: false, height: document.body.scrollHeight};
  try {
    for (const d of document.querySelectorAll('details')) d.open = true;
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
    for (const el of document.querySelectorAll('table, div.wide')) {
      if (el.scrollWidth > el.clientWidth + 1)
        res.scrolled.push(el.tagName + ' (' + el.scrollWidth + ' > ' + el.clientWidth + '): ' + el.textContent.slice(0, 60));
    }
    for (const a of document.querySelectorAll('nav a')) {
      const id = a.getAttribute('href').slice(1);
      if (!document.getElementById(id)) res.dead_links.push(a.getAttribute('href'));
    }
    for (const d of document.querySelectorAll('details.point')) {
      const k = d.dataset.point;
      const s = d.querySelector('summary');
      if (!s || !new RegExp('^\\s*Point ' + k + ':').test(s.textContent))
        res.wrong_point.push('section ' + k + ' summary: ' + (s ? s.textContent.slice(0, 60) : 'none'));
      let figs = 0;
      for (const f of d.querySelectorAll('figure')) {
        figs++;
        const cap = f.querySelector('figcaption');
        const svg = f.querySelector('svg');
        for (const [what, text] of [['caption', cap ? cap.textContent : ''], ['svg', svg ? svg.textContent : '']]) {
          const named = [...text.matchAll(/point ([0-9]+)/gi)].map(m => m[1]);
          if (named.length === 0 || named.some(j => j !== k))
            res.wrong_point.push('section ' + k + ' figure ' + figs + ' ' + what + ' names points ' + JSON.stringify(named));
        }
      }
      res.points.push({point: Number(k), figures: figs});
    }
    res.page_overflow = document.documentElement.scrollWidth > document.documentElement.clientWidth;
  } catch (e) { res.errors.push('check: ' + e); }
  const pre = document.createElement('pre');
  pre.id = 'platoon-check';
  pre.textContent = JSON.stringify(res);
  document.body.appendChild(pre);
});
</script>"#;

/// Renders `report` (a copy of it, the script injected) in Chromium, its
/// window `width` px wide, and returns the checking script's findings.
fn check_in_browser(chrome: &Path, report: &Path, work: &Path, width: u32) -> serde_json::Value {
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
            &format!("--window-size={width},900"),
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

fn chrome_or_skip() -> Option<PathBuf> {
    let chrome = chromium();
    if chrome.is_none() {
        if ci() {
            panic!("CI is set but chromium is not installed (.ci/run installs it)");
        }
        eprintln!("report_browser: skipped (no chromium in PATH; set CI to make this a failure)");
    }
    chrome
}

fn run_campaign(file: &Path, out: &Path) {
    let o = platoon(&[
        "campaign",
        "run",
        file.to_str().unwrap(),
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
}

/// The clean findings of a report: no script error, no image that fails,
/// no overflow, no sideways scroll, no dead link, no wrong point.
fn assert_clean(res: &serde_json::Value) {
    for key in [
        "errors",
        "failed_images",
        "overflow",
        "scrolled",
        "dead_links",
        "wrong_point",
    ] {
        assert_eq!(res[key], serde_json::json!([]), "{key}: {res}");
    }
    assert_eq!(res["page_overflow"], false, "{res}");
}

/// `html` with `css` appended to its style sheet, written as
/// `dir/name/report.html`.
fn altered(dir: &Path, name: &str, html: &str) -> PathBuf {
    let d = dir.join(name);
    std::fs::create_dir(&d).unwrap();
    std::fs::write(d.join("report.html"), html).unwrap();
    d.join("report.html")
}

#[test]
fn the_campaign_report_renders_in_chromium_with_every_figure_and_no_overflow() {
    let Some(chrome) = chrome_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    run_campaign(Path::new("tests/data/small.toml"), &out);
    let report = out.join("report.html");
    // a laptop's window, and a wide one: no table may scroll in either at
    // 2000 px (the key column used to be cut off in a 1200 px body)
    for width in [1280, 2000] {
        let res = check_in_browser(&chrome, &report, dir.path(), width);
        if width == 2000 {
            assert_clean(&res);
        } else {
            for key in ["errors", "failed_images", "overflow", "dead_links"] {
                assert_eq!(res[key], serde_json::json!([]), "{key}: {res}");
            }
            assert_eq!(res["page_overflow"], false, "{res}");
        }
        // success, progress, margins, spacing, delays, paired difference,
        // fault parameters
        assert_eq!(res["figures"], 7, "{res}");
        assert!(res["height"].as_u64().unwrap() > 2000, "{res}");
        assert_eq!(res["points"], serde_json::json!([]), "{res}");
    }
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.contains("<nav class=\"toc\">"), "no table of contents");
    // and the checks can fail: cells forced narrower than their text, an
    // image that does not load, a table boxed narrower than itself
    let broken = altered(
        dir.path(),
        "broken",
        &html
            .replacen(
                "</style>",
                "table{table-layout:fixed;width:200px}</style>",
                1,
            )
            .replacen("</h1>", "</h1><img src=\"missing.png\" alt=\"\">", 1),
    );
    let res = check_in_browser(&chrome, &broken, dir.path(), 2000);
    assert!(
        !res["overflow"].as_array().unwrap().is_empty(),
        "an overflowing cell went unnoticed: {res}"
    );
    assert_eq!(
        res["failed_images"].as_array().unwrap().len(),
        1,
        "a missing image went unnoticed: {res}"
    );
    let capped = altered(
        dir.path(),
        "capped",
        &html.replacen("</style>", "div.wide{max-width:500px}</style>", 1),
    );
    let res = check_in_browser(&chrome, &capped, dir.path(), 2000);
    assert!(
        !res["scrolled"].as_array().unwrap().is_empty(),
        "a table cut off in its box went unnoticed: {res}"
    );
}

/// A three-point sweep whose points differ in what they detect (low
/// thresholds, the shipped ones, thresholds nothing crosses).
const SWEEP: &str = r#"[campaign]
name = "sweep-report"
runs = 6
seed = 3
duration_s = 5.0
policies = ["paper", "none", "remove-vehicle"]

[faults]
per_platoon = [1, 2]
onset_s = [1.0, 3.0]

[faults.components]
U_m = 1.0
k = 1.0
"D_f:w" = 1.0
tau = 1.0

[faults.magnitude]
U_m = [0.3, 0.8]
k = [0.2, 0.6]
"D_f:w" = [0.5, 2.0]
tau = [1.0, 4.0]

[noise]
current_std_a = 0.001
speed_std_rad_s = 0.0005

[sweep]
mode = "zip"
"fdi.r1" = [0.1, 1.0, 1e6]
"fdi.r2" = [0.1, 0.5, 1e6]
"#;

#[test]
fn a_sweep_report_shows_every_point_labelled_and_folded() {
    let Some(chrome) = chrome_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sweep.toml");
    std::fs::write(&file, SWEEP).unwrap();
    let out = dir.path().join("s");
    run_campaign(&file, &out);
    let report = out.join("report.html");
    let html = std::fs::read_to_string(&report).unwrap();
    // each point's section shows that point's figures: its policies
    // table's detection rate is summary.json's of the point (and the
    // points differ, so a report of point 0 everywhere fails)
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let mut rates = Vec::new();
    for k in 0..3 {
        let rate = summary["points"][k]["policies"]["paper"]["detection"]["rate"]
            .as_f64()
            .unwrap();
        let at = html
            .find(&format!("<details class=\"point\" id=\"point-{k}\""))
            .unwrap_or_else(|| panic!("no section of point {k}"));
        let section = &html[at..];
        let section = &section[..section
            .find("</details>\n<details class=\"point\"")
            .unwrap_or(section.len())];
        let row = section
            .lines()
            .find(|l| l.starts_with("<tr><td>paper</td>"))
            .unwrap_or_else(|| panic!("no paper row at point {k}"));
        let cells: Vec<&str> = row.split("<td class=\"num\">").collect();
        // (the policy), runs, success, nominal, degraded, failed,
        // diverged, mean progress, detection rate
        let shown = cells[8].split('<').next().unwrap();
        assert_eq!(shown, format!("{rate:.4}"), "point {k}: {row}");
        rates.push(shown.to_string());
    }
    assert!(
        rates.iter().any(|r| *r != rates[0]),
        "the points do not differ: {rates:?}"
    );
    let res = check_in_browser(&chrome, &report, dir.path(), 2000);
    assert_clean(&res);
    // sweep.svg, then each point's seven figures, each labelled
    assert_eq!(res["figures"], 1 + 3 * 7, "{res}");
    assert_eq!(
        res["points"],
        serde_json::json!([
            {"point": 0, "figures": 7},
            {"point": 1, "figures": 7},
            {"point": 2, "figures": 7}
        ]),
        "{res}"
    );
    // folded, the report stays short (the failed-run tables used to make a
    // sweep's report over 14,000 px)
    let height = res["height"].as_u64().unwrap();
    assert!(
        height < 3500,
        "the folded report is {height} px tall: {res}"
    );
    // and the check can fail: a figure of point 0 in point 1's section
    let wrong = html.replacen(
        "Wilson interval), point 1\n",
        "Wilson interval), point 0\n",
        1,
    );
    assert_ne!(wrong, html, "the success figure's title names its point");
    let wrong = altered(dir.path(), "wrong", &wrong);
    let res = check_in_browser(&chrome, &wrong, dir.path(), 2000);
    let found = res["wrong_point"].as_array().unwrap();
    assert!(
        found.len() == 1
            && found[0]
                .as_str()
                .unwrap()
                .starts_with("section 1 figure 1 svg"),
        "a figure of the wrong point went unnoticed: {res}"
    );
}
