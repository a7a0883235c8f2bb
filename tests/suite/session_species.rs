//! A session with two species (the core of a mixed build): each species is moved with its own
//! input (here: another action space), its own agent per mode and its own ε; the journal keeps
//! the species in every record and a checkpoint table per species, and a resume gives every
//! species its agent back with the same Q(s, a) as journalled.

use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::image::ScanFrame;
use mamstm::instrument::safety::Guarded;
use mamstm::session::director::{Directive, Director, MoveResult};
use mamstm::session::journal::Journal;
use mamstm::session::journal::checkpoint;
use mamstm::session::journal::layout::RunDir;
use mamstm::session::record::StepRecord;
use mamstm::session::resume::load_species;
use mamstm::session::run::{MoietyPlan, Outcome, SessionConfig, spawn_directed};
use mamstm::vision::Detection;
use std::path::Path;
use std::time::Duration;

/// Moves block 0 (species 0) and block 1 (species 1) in turn to goals 2 nm to their right and
/// back, `laps` times each, then stops. It follows each block by the nearest detection.
struct Alternate {
    at: [(f64, f64); 2],
    home: [(f64, f64); 2],
    turn: usize,
    moves: usize,
}

impl Director for Alternate {
    fn overview(&self) -> ScanFrame {
        ScanFrame::square((0.0, 0.0), 30.0, 150)
    }

    fn budget(&self) -> u32 {
        60
    }

    fn track_radius(&self) -> f64 {
        3.0
    }

    fn next(&mut self, seen: &[(Detection, usize)], _last: Option<&MoveResult>) -> Directive {
        for p in &mut self.at {
            let near = seen.iter().min_by(|a, b| {
                let d = |x: &Detection| (x.x_nm - p.0).hypot(x.y_nm - p.1);
                d(&a.0).total_cmp(&d(&b.0))
            });
            if let Some((d, _)) = near.filter(|(d, _)| (d.x_nm - p.0).hypot(d.y_nm - p.1) < 3.0) {
                *p = (d.x_nm, d.y_nm);
            }
        }
        if self.turn == self.moves {
            return Directive::Done {
                why: "done".into(),
                notes: vec![],
                complete: true,
            };
        }
        let k = self.turn % 2;
        let h = self.home[k];
        let goal = if (self.turn / 2).is_multiple_of(2) { (h.0 + 2.0, h.1) } else { h };
        self.turn += 1;
        Directive::Move {
            plan: MoietyPlan {
                position_nm: self.at[k],
                goals: vec![goal],
            },
            species: k,
            notes: vec![],
        }
    }
}

fn inputs() -> (Input, Input) {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let a = Input::load(&repo.join("input.json")).unwrap();
    // Species 1: a coarser x axis, so its actions (and its table) differ from species 0's.
    let mut raw = a.raw.clone();
    raw.action_space.x_step_nm = 0.5;
    raw.q_learning.epsilon = 0.3;
    let b = raw.validate(repo).unwrap();
    assert_ne!(a.actions.len(), b.actions.len());
    (a, b)
}

fn config(a: &Input, b: &Input, runs: &Path) -> (SessionConfig, Settings) {
    let mut settings = Settings::default();
    settings.journal.checkpoint_every = 5;
    settings.journal.runs_dir = runs.display().to_string();
    let cfg = SessionConfig {
        max_steps: Some(400),
        seed: 7,
        species: vec![b.clone()],
        ..SessionConfig::new(a.clone(), settings.clone())
    };
    (cfg, settings)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_species_learns_with_its_own_agent_and_a_resume_gives_them_back() {
    let (a, b) = inputs();
    let tmp = tempfile::tempdir().unwrap();
    let (mut cfg, settings) = config(&a, &b, tmp.path());
    let home = [(-3.0, 0.0), (3.0, 0.0)];
    let plans: Vec<MoietyPlan> = home
        .iter()
        .map(|&p| MoietyPlan {
            position_nm: p,
            goals: vec![],
        })
        .collect();
    let inst = mamstm::session::simulated::sim_instrument(&a, &settings, &plans, 7, false);
    cfg.redeposit = Some(std::sync::Arc::new(inst.handle()));
    let journal = Journal::create(tmp.path(), &cfg).unwrap();
    let dir = journal.dir().clone();
    let director = Alternate {
        at: home,
        home,
        turn: 0,
        moves: 6,
    };
    let inst = Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5));
    let (_h, task) = spawn_directed(inst, cfg, journal, Some(Box::new(director)));
    let outcome = task.await.unwrap();
    assert!(matches!(outcome, Outcome::Finished | Outcome::StepLimit), "{outcome:?}");

    let text = std::fs::read_to_string(dir.file("journal.jsonl")).unwrap();
    let recs: Vec<StepRecord> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let of = |s: usize| recs.iter().filter(|r| r.species == s).collect::<Vec<_>>();
    let (r0, r1) = (of(0), of(1));
    assert!(!r0.is_empty() && !r1.is_empty(), "both species were moved: {} + {}", r0.len(), r1.len());
    // Species 1's actions come from its own space: x on −1.25 … 1.25 step 0.5, ε 0.3.
    let coarse = |x: f64| (((x + 1.25) / 0.5) - ((x + 1.25) / 0.5).round()).abs() < 1e-9;
    assert!(r1.iter().all(|r| coarse(r.action_values.2) && r.epsilon == 0.3), "species 1's records");
    assert!(r0.iter().all(|r| r.epsilon == a.raw.q_learning.epsilon));
    assert!(r0.iter().any(|r| !coarse(r.action_values.2)), "species 0 uses 0.25 nm steps");
    // Single-species records keep their format: no species key on species 0's lines.
    assert!(text.lines().any(|l| !l.contains("\"species\"")) && text.contains("\"species\":1"));
    // The stored inputs: species 1's beside input.json.
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.file("input-s1.json")).unwrap()).unwrap();
    assert_eq!(stored["action_space"]["x_step_nm"], 0.5);

    let cp = checkpoint::read(&dir).unwrap();
    let t1 = cp.table_of(1, "vertical").expect("species 1 has its own table");
    assert!(t1.file.as_deref().is_some_and(|f| f.starts_with("q-s1-vertical-")), "{t1:?}");
    let t0 = cp.table_of(0, "vertical").expect("species 0's table");
    assert!(t0.file.as_deref().is_some_and(|f| f.starts_with("q-vertical-")), "{t0:?}");

    // A resume rebuilds both agents from tables + records, each with the Q(s, a) journalled.
    let plan = mamstm::session::journal::plan::read(&dir).unwrap();
    let dir2 = RunDir::open(&dir.path).unwrap();
    let st = load_species(&dir2, &a, std::slice::from_ref(&b), &plan).unwrap();
    assert_eq!(st.mismatches, 0, "{:?}", st.notes);
    let mut got: Vec<(usize, usize)> = st.agents.iter().map(|ag| (ag.species, ag.actions.len())).collect();
    got.sort();
    assert_eq!(got, vec![(0, a.actions.len()), (1, b.actions.len())]);
    assert_eq!(st.species_modes.len(), 2);
    assert_eq!(st.species_modes[1].1, 0.3, "species 1 goes on with its own ε");
    let n = recs.len() as u64;
    assert_eq!(st.manipulations, n);
    let last1 = r1.last().unwrap().n;
    assert_eq!(st.last_n[2], last1, "slot 2 = species 1, vertical");

    // Without species 1's input the records of species 1 are refused, naming the species.
    let e = load_species(&dir2, &a, &[], &plan).unwrap_err();
    assert!(e.contains("species 1 is not in the run"), "{e}");
}
