//! Worst-case search (`platoon campaign search`, docs/campaigns.md,
//! "Worst-case search"): the most severe fault draws of a campaign toward
//! an event, found by the cross-entropy method used as an optimiser, beside
//! random search (the campaign's own runs `0, 1, ...`) on the same budget.
//!
//! Both search the same space, the campaign's fault draws as
//! `campaign::rare` sees them: a scenario is the sequence of words its
//! [`Slot`]s take, and each found run keeps its words, so that `campaign
//! replay` rebuilds it exactly (`sampling::faults_from_words`). The
//! cross-entropy search draws each stage from its proposal (mixed with the
//! nominal draws, `lambda`), and moves the proposal toward the stage's
//! elite, the `rho` fraction of lowest scores, unweighted: it optimises, it
//! does not estimate (a probability is `[rare]`'s question).

use super::metrics::RunMetrics;
use super::rare::{draw_runs, hit, lower_quantile, score, simulate_drawn, update, Drawn, Proposal};
use super::rows::faults_cell;
use super::sampling::{faults_from_words, Slot};
use super::spec::{CampaignSpec, CeSettings, RareEvent};
use crate::engine::Backend;
use crate::faults::Fault;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::rng::{streams, RunRng};
use crate::store::csv_number;
use std::sync::atomic::{AtomicBool, Ordering};

/// What to search for and with how many simulations.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSettings {
    pub event: RareEvent,
    /// The policy whose margin is minimised (index in the campaign's
    /// policies); `None`: the lowest over its policies.
    pub policy: Option<usize>,
    /// Runs per method (each run is one lane per policy and its fault-free
    /// twin).
    pub budget: u64,
    /// Most severe runs kept per method.
    pub top: usize,
    /// The cross-entropy stages (`stage_runs`, `elite` as `rho`,
    /// `smoothing` as `alpha`, `defensive` as `lambda`; `max_stages` is not
    /// used: the budget ends the search).
    pub ce: CeSettings,
}

/// The two methods, on the same budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    CrossEntropy,
    Random,
}

impl Method {
    pub const ALL: [Method; 2] = [Method::CrossEntropy, Method::Random];

    pub fn name(self) -> &'static str {
        match self {
            Method::CrossEntropy => "cross_entropy",
            Method::Random => "random",
        }
    }
}

/// One run a search found.
#[derive(Debug, Clone)]
pub struct Found {
    /// The run id: its plant, noise and spread streams (a random-search
    /// run is the campaign's run of this index).
    pub run: u64,
    /// The policy of the lowest score.
    pub policy: Policy,
    /// Its score toward the event (`campaign::rare::score`: at or below 0,
    /// or NaN, is the event).
    pub score: f64,
    /// Whether the run is the event under `policy`.
    pub hit: bool,
    /// Its place in its method's sequence (1-based).
    pub simulation: u64,
    /// The words of its fault draw, in draw order.
    pub words: Vec<u32>,
    pub faults: Vec<Fault>,
    /// Its row under `policy`.
    pub row: RunMetrics,
}

/// One method's search.
#[derive(Debug, Clone)]
pub struct MethodResult {
    pub method: Method,
    pub simulations: u64,
    /// The simulation (1-based) of the first run at the event.
    pub first_failure: Option<u64>,
    /// Runs at the event.
    pub failures: u64,
    /// The `top` most severe runs, lowest score first.
    pub top: Vec<Found>,
    /// `(simulations, best score so far)` after each stage or chunk.
    pub trace: Vec<(u64, f64)>,
}

/// What a worst-case search found.
#[derive(Debug, Clone)]
pub struct SearchResult {
    pub settings: SearchSettings,
    /// The cross-entropy search, then random search.
    pub methods: Vec<MethodResult>,
    pub seconds: f64,
    /// The backend's kind and adapter.
    pub backend: (String, String),
}

/// Most runs per method a search takes on.
pub const MAX_BUDGET: u64 = 10_000_000;

/// Most found runs kept per method.
pub const MAX_TOP: usize = 1000;

impl SearchSettings {
    /// The settings of a search of `spec` from a front end's arguments:
    /// the event (default: the file's `[rare] event`, else `failed`), the
    /// policy by name (default: `[rare] policy`, else the lowest of all),
    /// the budget and the number of runs kept; the cross-entropy settings
    /// are the file's `[rare]` ones (or their defaults). The messages name
    /// the arguments as `names` spells them.
    pub fn of(
        spec: &CampaignSpec,
        event: Option<&str>,
        policy: Option<&str>,
        budget: u64,
        top: usize,
        names: crate::Names,
    ) -> crate::Result<SearchSettings> {
        let usage = |m: String| crate::Error::usage(m);
        if spec.faults.is_none() {
            return Err(usage(format!(
                "campaign {}: a worst-case search varies the fault draws; the campaign has no [faults]",
                spec.name
            )));
        }
        if spec.sweep.is_some() {
            return Err(usage(format!(
                "campaign {}: a worst-case search runs one campaign, not a [sweep] (search a point's own file)",
                spec.name
            )));
        }
        let event = match event {
            None => spec.rare.as_ref().map_or(RareEvent::Failed, |r| r.event),
            Some(e) => RareEvent::ALL
                .into_iter()
                .find(|x| x.name() == e)
                .ok_or_else(|| {
                    usage(format!(
                        "{}: expected collision, lane_departure or failed",
                        names.arg("event", e)
                    ))
                })?,
        };
        let policy = match policy {
            None => spec.rare.as_ref().and_then(|r| r.adapt_for),
            Some(p) => Some(spec.policy_index(p).ok_or_else(|| {
                usage(format!(
                    "{}: not one of the campaign's policies ({})",
                    names.arg("policy", p),
                    spec.policy_names()
                ))
            })?),
        };
        if !(1..=MAX_BUDGET).contains(&budget) {
            return Err(usage(format!(
                "{}: expected 1 to {MAX_BUDGET} runs per method",
                names.arg("budget", budget)
            )));
        }
        if !(1..=MAX_TOP).contains(&top) {
            return Err(usage(format!(
                "{}: expected 1 to {MAX_TOP} runs kept per method",
                names.arg("top", top)
            )));
        }
        Ok(SearchSettings {
            event,
            policy,
            budget,
            top,
            ce: spec.rare.as_ref().map(|r| r.ce).unwrap_or_default(),
        })
    }
}

/// Orders scores from the most severe: NaN (a diverged margin counted as
/// the event) first, then ascending.
fn severity(a: f64, b: f64) -> std::cmp::Ordering {
    let key = |x: f64| if x.is_nan() { f64::NEG_INFINITY } else { x };
    key(a).total_cmp(&key(b))
}

/// The lowest score of a run's rows toward `event` (of `policy`, or of
/// every policy) and the index of its policy.
fn run_score(
    spec: &CampaignSpec,
    event: RareEvent,
    policy: Option<usize>,
    rows: &[RunMetrics],
) -> (f64, usize) {
    let g = spec.params.geometry();
    let of = |k: usize| score(event, &rows[k], &g, &spec.criteria);
    match policy {
        Some(k) => (of(k), k),
        None => (0..rows.len())
            .map(|k| (of(k), k))
            .min_by(|a, b| severity(a.0, b.0).then(a.1.cmp(&b.1)))
            .expect("a campaign has a policy"),
    }
}

/// A method's running tally.
struct Tally {
    r: MethodResult,
    /// Every scored run, kept to the `top` at the end.
    found: Vec<Found>,
}

impl Tally {
    fn new(method: Method) -> Tally {
        Tally {
            r: MethodResult {
                method,
                simulations: 0,
                first_failure: None,
                failures: 0,
                top: Vec::new(),
                trace: Vec::new(),
            },
            found: Vec::new(),
        }
    }

    /// Scores the simulated runs `drawn` (ids `ids`, rows `rows`); returns
    /// their scores.
    fn take(
        &mut self,
        spec: &CampaignSpec,
        s: &SearchSettings,
        drawn: &[Drawn],
        ids: &[u64],
        rows: &[Vec<RunMetrics>],
    ) -> Vec<f64> {
        let mut scores = Vec::with_capacity(drawn.len());
        for ((d, &run), r) in drawn.iter().zip(ids).zip(rows) {
            self.r.simulations += 1;
            let (x, k) = run_score(spec, s.event, s.policy, r);
            let is_hit = match s.policy {
                Some(p) => hit(s.event, &r[p]),
                None => r.iter().any(|row| hit(s.event, row)),
            };
            if is_hit {
                self.r.failures += 1;
                self.r.first_failure.get_or_insert(self.r.simulations);
            }
            scores.push(x);
            self.found.push(Found {
                run,
                policy: spec.policies[k],
                score: x,
                hit: hit(s.event, &r[k]),
                simulation: self.r.simulations,
                words: d.words.iter().map(|w| w.1).collect(),
                faults: d.faults.clone(),
                row: r[k].clone(),
            });
        }
        // only the most severe are kept (with room to sort them at the end)
        if self.found.len() > 4 * s.top.max(64) {
            self.keep(s.top);
        }
        let best = self
            .found
            .iter()
            .map(|f| f.score)
            .min_by(|a, b| severity(*a, *b));
        self.r
            .trace
            .push((self.r.simulations, best.unwrap_or(f64::INFINITY)));
        scores
    }

    fn keep(&mut self, top: usize) {
        self.found
            .sort_by(|a, b| severity(a.score, b.score).then(a.simulation.cmp(&b.simulation)));
        self.found.truncate(top);
    }

    fn finish(mut self, top: usize) -> MethodResult {
        self.keep(top);
        self.r.top = self.found;
        self.r
    }
}

/// The id of run `i` of cross-entropy stage `s`: apart from the campaign's
/// runs `0, 1, ...` (random search's) and from `[rare]`'s stages. A
/// search has fewer than `MAX_BUDGET` stages (at least one run each) of
/// fewer than 2^32 runs, so the fields never overlap.
fn stage_run_id(s: u64, i: u64) -> u64 {
    debug_assert!(s < MAX_BUDGET && i < 1 << 32);
    (1 << 62) | (s << 32) | i
}

/// Runs a worst-case search of `spec` (a campaign with `[faults]`) on
/// `backend`: the cross-entropy search, then random search, each on
/// `settings.budget` runs in stages of `settings.ce.stage_runs`.
/// `progress` hears the runs done of both methods' total; `cancel` stops it
/// between stages ([`crate::Error::Interrupted`]).
pub fn run_search(
    spec: &CampaignSpec,
    settings: &SearchSettings,
    backend: &dyn Backend,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64),
) -> crate::Result<SearchResult> {
    let t0 = std::time::Instant::now();
    let Some(m) = spec.faults.as_ref() else {
        return Err(crate::Error::usage(format!(
            "campaign {}: a worst-case search varies the fault draws; the campaign has no [faults]",
            spec.name
        )));
    };
    let s = settings;
    let total = 2 * s.budget;
    let stage = s.ce.stage_runs.max(1);
    let stopped = || {
        crate::Error::Interrupted(
            "interrupted: a search is not resumable; nothing was kept".to_string(),
        )
    };
    // the cross-entropy search
    let mut ce = Tally::new(Method::CrossEntropy);
    let mut q = Proposal::nominal(m);
    let mut k = 0u64;
    while ce.r.simulations < s.budget {
        if cancel.load(Ordering::Relaxed) {
            return Err(stopped());
        }
        let n = stage.min(s.budget - ce.r.simulations);
        let ids: Vec<u64> = (0..n).map(|i| stage_run_id(k, i)).collect();
        let drawn = draw_runs(m, &q, s.ce.lambda, spec.seed, &ids);
        let rows = simulate_drawn(spec, backend, &drawn, &ids)?;
        let scores = ce.take(spec, s, &drawn, &ids, &rows);
        // the elite, unweighted: an optimiser's update
        let level = lower_quantile(&scores, s.ce.rho);
        let elite: Vec<Drawn> = drawn
            .iter()
            .zip(&scores)
            .filter(|(_, &x)| x.is_nan() || x <= level)
            .map(|(d, _)| Drawn {
                weight: 1.0,
                ..d.clone()
            })
            .collect();
        q = update(&q, &elite.iter().collect::<Vec<_>>(), s.ce.alpha);
        k += 1;
        progress(ce.r.simulations, total);
    }
    // random search: the campaign's runs 0, 1, ..., their words recorded
    let mut random = Tally::new(Method::Random);
    while random.r.simulations < s.budget {
        if cancel.load(Ordering::Relaxed) {
            return Err(stopped());
        }
        let start = random.r.simulations;
        let n = stage.min(s.budget - start);
        let ids: Vec<u64> = (start..start + n).collect();
        let drawn: Vec<Drawn> = ids.iter().map(|&run| nominal_draw(spec, run)).collect();
        let rows = simulate_drawn(spec, backend, &drawn, &ids)?;
        random.take(spec, s, &drawn, &ids, &rows);
        progress(s.budget + random.r.simulations, total);
    }
    Ok(SearchResult {
        settings: s.clone(),
        methods: vec![ce.finish(s.top), random.finish(s.top)],
        seconds: t0.elapsed().as_secs_f64(),
        backend: (backend.kind().to_string(), backend.adapter()),
    })
}

/// Run `run`'s fault draw as the campaign draws it (`sampling::draw_run`),
/// with its words.
pub fn nominal_draw(spec: &CampaignSpec, run: u64) -> Drawn {
    let mut rng = RunRng::new(spec.seed, run, streams::FAULTS);
    let mut words = Vec::new();
    let faults = match &spec.faults {
        Some(m) => faults_from_words(m, |slot| {
            let x = rng.next_u32();
            words.push((slot, x));
            x
        }),
        None => Vec::new(),
    };
    Drawn {
        faults,
        words,
        weight: 1.0,
    }
}

/// The faults of `spec`'s fault model from a found run's `words` (in draw
/// order), as `campaign replay` rebuilds it; an error where the words do
/// not fit the model (too few or too many).
pub fn faults_of_words(spec: &CampaignSpec, words: &[u32]) -> Result<Vec<Fault>, String> {
    let Some(m) = spec.faults.as_ref() else {
        return Err("the campaign has no [faults]".into());
    };
    let mut it = words.iter();
    let mut short = false;
    let faults = faults_from_words(m, |_: Slot| {
        it.next().copied().unwrap_or_else(|| {
            short = true;
            0
        })
    });
    if short || it.next().is_some() {
        return Err(format!(
            "{} words do not make one draw of the campaign's fault model",
            words.len()
        ));
    }
    Ok(faults)
}

/// A found run's words as stored in `search.csv`: 8 hex digits each,
/// joined by spaces.
pub fn words_cell(words: &[u32]) -> String {
    words
        .iter()
        .map(|w| format!("{w:08x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// [`words_cell`] read back.
pub fn parse_words(cell: &str) -> Result<Vec<u32>, String> {
    cell.split_whitespace()
        .map(|w| {
            u32::from_str_radix(w, 16)
                .ok()
                .filter(|_| w.len() == 8)
                .ok_or_else(|| format!("{w:?} is not a word of 8 hex digits"))
        })
        .collect()
}

/// The file of a worst-case search's found runs (`campaign search`).
pub const SEARCH_FILE: &str = "search.csv";

/// The columns of `search.csv`: one row per found run of each method,
/// most severe first; the run's full row is in the folder's `runs.csv`.
pub const SEARCH_COLUMNS: [&str; 10] = [
    "method",
    "rank",
    "simulation",
    "run",
    "policy",
    "score",
    "event",
    "outcome",
    "faults",
    "words",
];

/// A `search.csv` record: a found run of `method` at `rank` (1-based).
pub fn search_record(method: Method, rank: usize, f: &Found) -> [String; 10] {
    [
        method.name().to_string(),
        rank.to_string(),
        f.simulation.to_string(),
        f.run.to_string(),
        f.policy.name().to_string(),
        csv_number(f.score),
        if f.hit { "1" } else { "0" }.to_string(),
        f.row.outcome.name().to_string(),
        faults_cell(&f.faults),
        words_cell(&f.words),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_round_trip_and_bad_cells_are_refused() {
        let w = vec![0, 1, 0xdead_beef, u32::MAX];
        assert_eq!(words_cell(&w), "00000000 00000001 deadbeef ffffffff");
        assert_eq!(parse_words(&words_cell(&w)).unwrap(), w);
        assert_eq!(parse_words("").unwrap(), Vec::<u32>::new());
        for bad in ["123", "xyzxyzxy", "000000001", "-0000001"] {
            assert!(parse_words(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn severity_puts_nan_first_then_ascending() {
        let mut v = [3.0, f64::NAN, -1.0, 0.0, f64::INFINITY];
        v.sort_by(|a, b| severity(*a, *b));
        assert!(v[0].is_nan());
        assert_eq!(&v[1..], &[-1.0, 0.0, 3.0, f64::INFINITY]);
    }

    #[test]
    fn stage_ids_are_apart_from_the_campaigns_runs() {
        // the campaign's runs, random search's, and [rare]'s stage ids
        // ((stage + 1) << 40 | i, at most 50 stages) are all below 2^46
        let lowest = stage_run_id(0, 0);
        assert!(lowest >= 1 << 62);
        const { assert!(crate::campaign::spec::MAX_RUNS_PER_PROCESS < 1 << 46) };
        // the largest: the last stage of the largest budget, its last run
        let highest = stage_run_id(MAX_BUDGET - 1, (1 << 32) - 1);
        assert!(highest < 1 << 63, "{highest:x}");
        // distinct across the fields' whole ranges
        let mut seen = std::collections::HashSet::new();
        for s in [0, 1, 2, 1000, MAX_BUDGET - 1] {
            for i in [0, 1, 999, (1 << 32) - 1] {
                assert!(seen.insert(stage_run_id(s, i)), "{s} {i}");
            }
        }
    }
}
