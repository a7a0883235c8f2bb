//! Screen tests: full frames at 80×24 and 160×48 (insta), ASM colours, small terminals, help.

use crate::tui_common;

use mamstm::config::mask_file::Verdict;
use mamstm::session::snapshot::MaskCell;
use mamstm::ui::app::Page;
use mamstm::ui::theme::{Theme, mask_glyph};
use ratatui::buffer::Buffer;
use ratatui::style::Color;
use tui_common::{demo_app, render, text};

#[test]
fn main_page_80x24() {
    insta::assert_snapshot!("main_80x24", text(&render(&demo_app(), 80, 24)));
}

#[test]
fn full_screen_160x48() {
    insta::assert_snapshot!("full_160x48", text(&render(&demo_app(), 160, 48)));
}

#[test]
fn compact_pages_80x24() {
    for page in [Page::Asm, Page::Rewards, Page::Log] {
        let mut app = demo_app();
        app.page = page;
        app.push_log("manipulation 125: reward +0.350, d = 2.62 nm".into());
        insta::assert_snapshot!(format!("page_{}_80x24", page.title().to_lowercase()), text(&render(&app, 80, 24)));
    }
}

#[test]
fn help_overlay_lists_every_binding() {
    let mut app = demo_app();
    app.help = true;
    let screen = text(&render(&app, 160, 48));
    for &(action, ..) in mamstm::keymap::ACTIONS {
        assert!(screen.contains(action.description()), "help lacks {action:?}:\n{screen}");
    }
    assert!(screen.contains("Shift-Left/H"), "{screen}");
}

#[test]
fn help_overlay_at_80x24_shows_every_description_whole() {
    let mut app = demo_app();
    app.help = true;
    let screen = text(&render(&app, 80, 24));
    // Wrapped descriptions continue on the next line: compare the words in order, ignoring the
    // line breaks, borders and the other column.
    let words: Vec<&str> = screen.split(|c: char| c.is_whitespace() || c == '│').filter(|w| !w.is_empty()).collect();
    let flat = words.join(" ");
    for &(action, ..) in mamstm::keymap::ACTIONS {
        let desc = action.description();
        let first = desc.split_whitespace().next().unwrap();
        let last = desc.split_whitespace().last().unwrap();
        assert!(flat.contains(first) && flat.contains(last), "help at 80×24 cuts {desc:?}:\n{screen}");
    }
    assert!(screen.contains("vertical ↔ lateral"), "{screen}");
}

#[test]
fn too_small_says_how_much_room_is_needed() {
    let screen = text(&render(&demo_app(), 60, 20));
    assert!(screen.contains("needs 80×24; this terminal is 60×20"), "{screen}");
}

#[test]
fn resize_switches_layout() {
    let app = demo_app();
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(160, 48)).unwrap();
    mamstm::ui::run::draw(&mut t, &app).unwrap();
    assert!(
        text(t.backend().buffer()).contains("Action space mask"),
        "full layout shows the ASM table"
    );
    t.backend_mut().resize(80, 24);
    mamstm::ui::run::draw(&mut t, &app).unwrap();
    let screen = text(t.backend().buffer());
    assert!(screen.contains("1 Main") && !screen.contains("Action space mask"), "{screen}");
    t.backend_mut().resize(50, 10);
    mamstm::ui::run::draw(&mut t, &app).unwrap();
    assert!(text(t.backend().buffer()).contains("needs 80×24"));
}

/// Foreground colours of every cell showing `glyph`, status bar excluded.
fn colours_of(buf: &Buffer, glyph: char) -> Vec<Color> {
    let g = glyph.to_string();
    let mut out = vec![];
    for y in 0..buf.area.height - 1 {
        for x in 0..buf.area.width {
            if buf[(x, y)].symbol() == g {
                out.push(buf[(x, y)].fg);
            }
        }
    }
    out
}

#[test]
fn asm_cells_are_coloured_by_verdict() {
    let mut app = demo_app();
    app.page = Page::Asm;
    let buf = render(&app, 80, 24);
    let expect = [
        (MaskCell::Measured(Verdict::Moved), Color::Green),
        (MaskCell::Measured(Verdict::Unchanged), Color::Yellow),
        (MaskCell::Measured(Verdict::PickedUp), Color::Red),
        (MaskCell::Measured(Verdict::NotMeasured), Color::Blue),
        (MaskCell::Allowed, Color::Cyan),
        (MaskCell::Excluded, Color::DarkGray),
    ];
    for (cell, colour) in expect {
        let found = colours_of(&buf, mask_glyph(cell));
        assert!(found.len() > 1, "{cell:?}: grid and legend expected, found {found:?}");
        assert!(found.iter().all(|c| *c == colour), "{cell:?}: {found:?}, expected {colour:?}");
    }
}

#[test]
fn no_color_draws_glyphs_without_colour() {
    let mut app = demo_app();
    app.theme = Theme::new(false);
    app.page = Page::Asm;
    let buf = render(&app, 80, 24);
    let moved = colours_of(&buf, mask_glyph(MaskCell::Measured(Verdict::Moved)));
    assert!(!moved.is_empty() && moved.iter().all(|c| *c == Color::Reset), "{moved:?}");
    let full = render(&app, 160, 48);
    let coloured = full
        .content
        .iter()
        .filter(|c| !matches!(c.fg, Color::Reset) || !matches!(c.bg, Color::Reset))
        .count();
    assert_eq!(coloured, 0, "NO_COLOR must not paint any cell");
}

#[test]
fn goal_edit_shows_the_cursor_position() {
    let mut app = demo_app();
    app.cursor = Some((3.0, 1.0));
    let screen = text(&render(&app, 80, 24));
    assert!(screen.contains("Goal edit: cursor (3.00, 1.00) nm"), "{screen}");
    assert!(screen.contains("Enter add"), "status bar shows the edit keys:\n{screen}");
}

/// Render time of a full 160×48 frame; run with `--ignored --nocapture`.
#[test]
#[ignore]
fn render_time_160x48() {
    let app = demo_app();
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(160, 48)).unwrap();
    let n = 300;
    let mut app2 = demo_app();
    let start = std::time::Instant::now();
    for i in 0..n {
        // Alternate two states so every frame has real changes to diff.
        let a = if i % 2 == 0 {
            &app
        } else {
            app2.view.zoom = 1.3;
            &app2
        };
        mamstm::ui::run::draw(&mut t, a).unwrap();
    }
    let us = start.elapsed().as_micros() as f64 / f64::from(n);
    println!("full 160x48 frame: {us:.0} µs");
    assert!(us < 20_000.0, "{us} µs per frame");
}

#[test]
#[ignore = "prints the help overlay at 80×24 for a look"]
fn print_help_80x24() {
    let mut app = demo_app();
    app.help = true;
    println!("{}", text(&render(&app, 80, 24)));
}

/// The events log (issue 30 §4): the filter hides the flood of manipulation lines, PageUp
/// scrolls back and the title says how far, a long line wraps at spaces, and a warning stays in
/// the status line until Esc.
#[test]
fn events_log_filters_scrolls_wraps_and_keeps_a_warning_until_acknowledged() {
    use mamstm::session::Event;
    use ratatui::crossterm::event::KeyCode;
    let mut app = demo_app();
    app.page = Page::Log;
    app.push_event(&Event::Warning("the lateral mask is the built-in one: measure yours".into()));
    for n in 1..=40 {
        app.push_event(&Event::StepDone {
            n,
            reward: 0.1,
            d_after_nm: 2.62,
        });
    }
    app.push_event(&Event::Info(
        "ASM: 12 of 62 pairs moved; wrote runs/20261218T000000Z-abcd/mask/mask.json — point input.json's \"mask\" to it".into(),
    ));
    let screen = text(&render(&app, 80, 24));
    assert!(!screen.contains("warning: the lateral"), "scrolled away in the log:\n{screen}");
    let bar = screen.lines().last().unwrap();
    assert!(bar.contains("! ASM: 12 of 62"), "the file written is in the status line: {bar}");
    // Word wrap: the path is cut only because it is longer than a row; numbers stay whole.
    assert!(screen.contains("d = 2.62 nm"), "{screen}");
    // f: no manipulation lines; the warning is back in view.
    app.on_key(&tui_common::key(KeyCode::Char('f')));
    let screen = text(&render(&app, 80, 24));
    assert!(screen.contains("no manipulations") && screen.contains("warning: the lateral"), "{screen}");
    assert!(!screen.contains("manipulation 40:"), "{screen}");
    // f again: manipulations only; PageUp scrolls back ten.
    app.on_key(&tui_common::key(KeyCode::Char('f')));
    app.on_key(&tui_common::key(KeyCode::PageUp));
    let screen = text(&render(&app, 80, 24));
    assert!(
        screen.contains("10 back") && screen.contains("manipulation 30:") && !screen.contains("manipulation 40:"),
        "{screen}"
    );
    app.on_key(&tui_common::key(KeyCode::End));
    assert!(text(&render(&app, 80, 24)).contains("manipulation 40:"));
    // Esc acknowledges the notice.
    app.on_key(&tui_common::key(KeyCode::Esc));
    assert!(!text(&render(&app, 80, 24)).lines().last().unwrap().contains("! ASM"));
}

/// The fitted map keeps its scale while the moiety steps inside it and while goals are added
/// inside it; it rescales once something leaves it (issue 30 §5).
#[test]
fn fitted_map_keeps_its_scale_until_something_leaves_it() {
    use mamstm::ui::viewport::bounds;
    let mut app = demo_app();
    let at = |app: &mamstm::ui::App| bounds(&app.snapshot, app.view, 78, 20);
    let first = at(&app);
    for k in 1..=8 {
        let mut s = (*app.snapshot).clone();
        let m = &mut s.moieties[0];
        m.pose.x += 0.15 * f64::from(k);
        m.path.push((m.pose.x, m.pose.y));
        if k == 4 {
            m.goals.push((2.0, 2.0));
        }
        app.set_snapshot(std::sync::Arc::new(s));
        assert_eq!(at(&app), first, "step {k} rescaled the map");
    }
    let mut s = (*app.snapshot).clone();
    s.moieties[0].goals.push((30.0, 30.0));
    app.set_snapshot(std::sync::Arc::new(s));
    let grown = at(&app);
    assert!(
        grown.x[1] >= 30.0 && grown.y[1] >= 30.0,
        "a goal outside the view is brought in: {grown:?}"
    );
}

/// The demo app with a last scan: a bright bump on the active moiety, on a flat background.
fn app_with_scan() -> mamstm::ui::App {
    use mamstm::image::{ScanFrame, ScanImage};
    let mut app = demo_app();
    let mut s = (*app.snapshot).clone();
    let frame = ScanFrame::square((1.2, -0.8), 6.0, 64);
    let data = (0..64 * 64)
        .map(|i| {
            let (c, r) = ((i % 64) as f64 - 32.0, (i / 64) as f64 - 32.0);
            (-(c * c + r * r) / 40.0).exp() as f32
        })
        .collect();
    s.image = Some(std::sync::Arc::new(ScanImage {
        frame,
        channel: "Z".into(),
        unit: "nm".into(),
        data,
    }));
    app.set_snapshot(std::sync::Arc::new(s));
    app
}

/// The screens of docs/tui.md: `cargo test --release --test tui_screen print_screens --
/// --ignored --nocapture`.
#[test]
#[ignore = "prints the 80×24 and 120×40 screens of docs/tui.md"]
fn print_screens() {
    let app = app_with_scan();
    for (w, h) in [(80, 24), (120, 40)] {
        println!("{w}×{h}:\n{}", text(&render(&app, w, h)));
    }
}

/// The last scan is drawn beside the map where the map has room, as half-blocks in the
/// 256-colour greys with the moiety marked; `i` puts it in the map's place, then hides it
/// (issue 30 §3).
#[test]
fn last_scan_beside_the_map_then_instead_then_off() {
    let mut app = app_with_scan();
    let buf = render(&app, 160, 48);
    let screen = text(&buf);
    assert!(screen.contains("Scan Z (nm) · 6.0×6.0 nm · 64×64 px"), "{screen}");
    assert!(screen.contains("Surface (nm)"), "the map stays beside it:\n{screen}");
    let greys: Vec<u8> = buf
        .content()
        .iter()
        .filter(|c| c.symbol() == "▀")
        .filter_map(|c| match c.fg {
            Color::Indexed(g) => Some(g),
            _ => None,
        })
        .collect();
    assert!(greys.len() > 500, "half-block pixels: {}", greys.len());
    assert!(greys.iter().all(|g| (232..=255).contains(g)), "greys of the 256-colour palette");
    assert!(greys.iter().max().unwrap() - greys.iter().min().unwrap() > 15, "the bump stands out");
    assert!(screen.contains('●'), "the moiety is marked on the scan:\n{screen}");
    app.on_key(&tui_common::ch('i'));
    let screen = text(&render(&app, 160, 48));
    assert!(screen.contains("Scan Z (nm)") && !screen.contains("Surface (nm)"), "{screen}");
    app.on_key(&tui_common::ch('i'));
    let screen = text(&render(&app, 160, 48));
    assert!(!screen.contains("Scan Z (nm)") && screen.contains("Surface (nm)"), "{screen}");
    // At 120×40 both fit; at 80×24 the map keeps its place unless the scan is asked for.
    app.on_key(&tui_common::ch('i'));
    let screen = text(&render(&app, 120, 40));
    assert!(screen.contains("Scan Z (nm)") && screen.contains("Surface (nm)"), "{screen}");
    assert!(!text(&render(&app, 80, 24)).contains("Scan Z (nm)"));
}

/// A moiety is drawn as its footprint (input.json's length × width along its orientation), not
/// a dot of a fixed size: a 6 × 3 nm molecule covers many more cells than a 0.3 nm adatom
/// (issue 30 §3).
#[test]
fn a_moiety_is_drawn_as_its_footprint() {
    use mamstm::config::input::MoietyFile;
    let cells = |m: MoietyFile| {
        let mut app = demo_app();
        let mut s = (*app.snapshot).clone();
        s.moiety = Some(m);
        app.set_snapshot(std::sync::Arc::new(s));
        let buf = render(&app, 160, 48);
        buf.content().iter().filter(|c| c.fg == Color::LightYellow && c.symbol() != " ").count()
    };
    let big = cells(MoietyFile {
        length_nm: 6.0,
        width_nm: 3.0,
        isotropic: false,
        keep_out_nm: None,
    });
    let small = cells(MoietyFile {
        length_nm: 0.3,
        width_nm: 0.3,
        isotropic: true,
        keep_out_nm: None,
    });
    assert!(big > 2 * small && big > 20, "footprint cells: 6 × 3 nm {big}, 0.3 nm {small}");
}
