//! The TUI's plan view of a build: sites filled / open, block → site lines, the route under way,
//! `k of n sites`, and the skip / re-plan keys (bound in config, listed in the help).

use crate::tui_common;

use mamstm::config::settings::Settings;
use mamstm::keymap::{Action, Bindings};
use mamstm::session::Command;
use mamstm::ui::App;
use mamstm::ui::fake::{demo_build_snapshot, demo_mixed_build_snapshot, demo_snapshot};
use mamstm::ui::theme::Theme;
use ratatui::buffer::Buffer;
use ratatui::style::Color;
use std::collections::BTreeMap;
use std::sync::Arc;
use tui_common::{ch, drive, render, text};

fn build_app(bindings: Bindings) -> App {
    let mut app = App::new(Arc::new(demo_build_snapshot()), &Settings::default(), bindings);
    app.theme = Theme::new(true);
    app
}

/// Where `what` starts on screen (column, row).
fn find(buf: &Buffer, what: &str) -> Option<(u16, u16)> {
    let first = what.chars().next()?.to_string();
    for y in 0..buf.area.height {
        for x in 0..buf.area.width {
            let here: String = (x..buf.area.width.min(x + what.chars().count() as u16))
                .map(|i| buf[(i, y)].symbol())
                .collect();
            if buf[(x, y)].symbol() == first && here == what {
                return Some((x, y));
            }
        }
    }
    None
}

#[test]
fn build_main_page_80x24() {
    insta::assert_snapshot!("build_80x24", text(&render(&build_app(Bindings::default()), 80, 24)));
}

#[test]
fn build_full_screen_160x48() {
    insta::assert_snapshot!("build_160x48", text(&render(&build_app(Bindings::default()), 160, 48)));
}

#[test]
fn sites_are_coloured_by_state_and_progress_is_in_the_title() {
    let buf = render(&build_app(Bindings::default()), 160, 48);
    let screen = text(&buf);
    assert!(screen.contains("Build: 2 of 6 sites filled · plan 3"), "{screen}");
    let colour = |label: &str| {
        let (x, y) = find(&buf, label).unwrap_or_else(|| panic!("{label} not on screen:\n{screen}"));
        buf[(x, y)].fg
    };
    // A site is its species' open glyph (○ for the one species), its number beside it.
    assert_eq!(colour("○0"), Color::LightGreen, "filled site");
    assert_eq!(colour("○1"), Color::LightGreen, "filled site");
    assert_eq!(colour("○2"), Color::Yellow, "the site of the move under way");
    assert_eq!(colour("○4"), Color::White, "open site");
    assert!(find(&buf, "✗").is_some(), "the skipped block is marked:\n{screen}");
    // A planned block is the filled glyph, as in the report's SVG (filled circle).
    assert!(find(&buf, "●").is_some(), "planned blocks are marked:\n{screen}");
    assert!(screen.contains("○ site ● block  ✗ skipped"), "the legend:\n{screen}");
    assert!(screen.contains("n skip") && screen.contains("b re-plan"), "status bar keys:\n{screen}");
}

#[test]
fn a_mixed_build_names_each_sites_species_and_the_moving_one() {
    let mut app = App::new(Arc::new(demo_mixed_build_snapshot()), &Settings::default(), Bindings::default());
    app.theme = Theme::new(true);
    let buf = render(&app, 160, 48);
    let screen = text(&buf);
    assert!(screen.contains("plan 3 · moving Ag"), "{screen}");
    // Even sites Ag (circle), odd ones H2Pc (square), as the SVG draws them; the legend names them.
    for label in ["○0", "□1", "○2", "□5"] {
        assert!(find(&buf, label).is_some(), "{label} not on screen:\n{screen}");
    }
    assert!(screen.contains("○● Ag  □■ H2Pc  ✗ skipped"), "{screen}");
    // The block under way named with its species; planned blocks marked by species.
    assert!(screen.contains("block → site") && screen.contains("(Ag)"), "{screen}");
    let links_to_h2pc = app
        .snapshot
        .build
        .as_ref()
        .unwrap()
        .links
        .iter()
        .skip(1)
        .any(|(_, s)| app.snapshot.build.as_ref().unwrap().sites[*s].species == 1);
    assert!(links_to_h2pc && screen.contains('■'), "an H2Pc block planned, marked ■: {screen}");
    // One species: no names (the single-species screens above stay as they were).
    assert!(!text(&render(&build_app(Bindings::default()), 160, 48)).contains("H2Pc"));
}

#[test]
fn outside_a_build_the_map_and_bar_are_unchanged() {
    let screen = text(&render(&tui_common::demo_app(), 80, 24));
    assert!(screen.contains("Surface (nm)") && !screen.contains("Build:"), "{screen}");
    assert!(!screen.contains("n skip"), "{screen}");
}

#[tokio::test]
async fn skip_and_replan_keys_send_session_commands() {
    let d = drive(demo_build_snapshot(), (80, 24), vec![ch('n'), ch('b')]).await;
    assert_eq!(d.received, vec![Command::SkipBlock, Command::Replan]);
    // The fake applied both: two more plans, one skipped block more.
    assert!(d.screen.contains("plan 5"), "{}", d.screen);
}

#[tokio::test]
async fn skip_outside_a_build_is_explained_not_sent() {
    let d = drive(demo_snapshot(), (80, 24), vec![ch('n')]).await;
    assert!(d.received.is_empty(), "{:?}", d.received);
    assert!(d.screen.contains("skip block: only while a structure is built"), "{}", d.screen);
}

#[tokio::test]
async fn goal_and_mask_keys_are_refused_in_a_build_not_sent() {
    for key in ['A', 'g', 'r', 'R', 's', 'd'] {
        let d = drive(demo_build_snapshot(), (100, 30), vec![ch(key)]).await;
        assert!(d.received.is_empty(), "{key}: {:?}", d.received);
        assert!(d.screen.contains("not in a build"), "{key}: {}", d.screen);
        assert!(d.screen.contains("Build:"), "{key}: still the main page with the plan: {}", d.screen);
    }
}

#[test]
fn a_build_that_stopped_short_says_so_in_the_status() {
    let mut s = demo_build_snapshot();
    s.status = mamstm::session::RunStatus::Finished;
    let app = App::new(Arc::new(s), &Settings::default(), Bindings::default());
    let screen = text(&render(&app, 160, 48));
    assert!(screen.contains("build stopped short"), "{screen}");
    assert!(!screen.contains("finished: instrument"), "{screen}");
}

#[tokio::test]
async fn the_bar_offers_what_the_moment_allows() {
    // A question open: yes or no, nothing else.
    let d = drive(demo_build_snapshot(), (100, 30), vec![ch('x')]).await;
    let bar = d.screen.lines().last().unwrap_or_default().to_string();
    assert!(
        bar.contains("y yes") && bar.contains("any other key: no") && !bar.contains("skip"),
        "{bar}"
    );
    // The session over: nothing to pause, skip or abort.
    let mut s = demo_build_snapshot();
    s.status = mamstm::session::RunStatus::Finished;
    let screen = text(&render(&App::new(Arc::new(s), &Settings::default(), Bindings::default()), 100, 30));
    let bar = screen.lines().last().unwrap_or_default();
    assert!(
        bar.contains("q quit") && !bar.contains("pause") && !bar.contains("skip") && !bar.contains("abort"),
        "{bar}"
    );
}

#[test]
fn a_question_shows_even_on_a_terminal_too_small_for_the_layout() {
    let mut app = build_app(Bindings::default());
    app.question = Some(mamstm::ui::app::Question::Abort);
    let screen = text(&render(&app, 60, 12));
    assert!(
        screen.contains("needs") && screen.contains("Abort the run?") && screen.contains("any other key = no"),
        "{screen}"
    );
}

#[test]
fn rebound_keys_show_in_the_bar_and_the_help() {
    let cfg: BTreeMap<String, String> = [("skip_block", "N"), ("replan", "Ctrl-r")]
        .iter()
        .map(|(a, k)| (a.to_string(), k.to_string()))
        .collect();
    let b = Bindings::from_config(&cfg).unwrap();
    assert_eq!(b.label(Action::SkipBlock), "N");
    let mut app = build_app(b);
    let screen = text(&render(&app, 160, 48));
    assert!(screen.contains("N skip") && screen.contains("Ctrl-r re-plan"), "{screen}");
    app.help = true;
    let help = text(&render(&app, 160, 48));
    assert!(help.contains("build: skip this block") && help.contains("Ctrl-r"), "{help}");
}

#[test]
fn an_attached_front_end_gets_the_plan_over_the_protocol() {
    use mamstm::host::protocol::{HostMsg, decode_host, encode};
    let s = demo_build_snapshot();
    let line = encode(&HostMsg::Snapshot(Box::new(s.clone())));
    assert!(line.contains("\"build\""), "{line}");
    assert_eq!(decode_host(&line).unwrap(), HostMsg::Snapshot(Box::new(s)));
    // A host without builds (an older one) sends no `build`: it reads as None.
    let plain = encode(&HostMsg::Snapshot(Box::new(demo_snapshot()))).replace(",\"build\":null", "");
    assert!(!plain.contains("build"), "{plain}");
    let HostMsg::Snapshot(back) = decode_host(&plain).unwrap() else {
        panic!("a snapshot")
    };
    assert!(back.build.is_none());
}

#[test]
fn after_an_abort_keys_say_so_and_an_ended_run_closes_its_question() {
    let mut app = build_app(Bindings::default());
    app.on_key(&ch('x'));
    let out = app.on_key(&ch('y'));
    assert_eq!(out.commands, vec![Command::Abort]);
    for key in ['n', 'b', 'p', 'm'] {
        let out = app.on_key(&ch(key));
        assert!(out.commands.is_empty(), "{key}: {:?}", out.commands);
        assert!(
            app.message.as_deref().unwrap_or_default().contains("aborting"),
            "{key}: {:?}",
            app.message
        );
    }
    // A question open when the run ends by itself: nothing left to confirm.
    let mut app = build_app(Bindings::default());
    app.on_key(&ch('q'));
    assert!(app.question.is_some());
    let mut s = demo_build_snapshot();
    s.status = mamstm::session::RunStatus::Finished;
    app.set_snapshot(Arc::new(s));
    assert!(app.question.is_none());
}

#[test]
fn a_skip_message_goes_once_the_next_plan_is_made() {
    let mut app = build_app(Bindings::default());
    app.on_key(&ch('n'));
    assert_eq!(app.message.as_deref(), Some("skip block: at the next step"));
    let mut s = demo_build_snapshot();
    s.build.as_mut().unwrap().plans += 1;
    app.set_snapshot(Arc::new(s));
    assert_eq!(app.message, None);
}

/// At 100×32 nothing is printed over anything: with the tip on site 4 and a skipped block on
/// site 3, each site keeps its glyph and number, the ✗ and the tip's label go beside (issue 30
/// §5: `○4 Agtip`, and the ✗ over a site number).
#[test]
fn labels_never_overlap_tip_and_skipped_blocks_included() {
    let mut s = demo_mixed_build_snapshot();
    let b = s.build.as_mut().unwrap();
    let (site3, site4) = (b.sites[3].at_nm, b.sites[4].at_nm);
    b.skipped = vec![site3];
    s.tip_nm = Some(site4);
    let mut app = App::new(Arc::new(s), &Settings::default(), Bindings::default());
    app.theme = Theme::new(true);
    let buf = render(&app, 100, 32);
    let screen = text(&buf);
    for label in ["□", "○", "✗", "×", "tip"] {
        assert!(find(&buf, label).is_some(), "{label} not on screen:\n{screen}");
    }
    // Each number right or left of its glyph.
    assert!(screen.contains("□3") || screen.contains("3□"), "{screen}");
    assert!(screen.contains("○4") || screen.contains("4○"), "{screen}");
    for glued in ["○4tip", "tip4", "✗3", "3✗", "×tip4", "4×"] {
        assert!(!screen.contains(glued), "{glued} on screen:\n{screen}");
    }
    let ring = find(&buf, "○4").or_else(|| find(&buf, "4○").map(|(x, y)| (x + 1, y))).unwrap();
    assert_ne!(find(&buf, "×"), Some(ring), "the tip mark does not replace the site's glyph");
}
