//! What a result looks like: the files of a scenario and of a campaign
//! rendered from their results (CSV, JSON, SVG, HTML, the FMU's zip), handed
//! to [`crate::store`] to keep. The report computes no statistic: every
//! figure it shows comes reduced from `campaign` or recorded from `sim`.

pub mod campaign;
pub mod fmu;
pub mod plots;
pub mod rare;
pub mod roc;
pub mod scenario;
pub mod search;
pub mod sweep;

/// `text` for HTML element content and attribute values: `&`, `<`, `>`,
/// `"` and `'` replaced by their character references.
pub fn html_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}
