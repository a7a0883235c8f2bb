//! `mamstm check`: validate input.json and the config, then print a summary (or `--explain`
//! every input.json key).

use super::files::Common;
use clap::Args;

/// `mamstm check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: Common,
    /// Print the reference of every input.json key (meaning, unit, default, range, paper section).
    #[arg(long)]
    pub explain: bool,
}

/// Runs `mamstm check`.
pub fn run(args: &CheckArgs) -> anyhow::Result<()> {
    if args.explain {
        print!("{}", crate::config::explain::markdown());
        return Ok(());
    }
    let (input, settings) = args.common.load()?;
    println!("input:   {}", args.common.input.display());
    println!("config:  {}", args.common.config.display());
    println!("mode:    {}", input.raw.mode.name());
    println!("agent:   {} (docs/agents.md)", input.raw.agent.name());
    println!("|S|:     {} = {} d × {} φ", input.states.len(), input.states.d.len, input.states.phi.len);
    // Each mode has its own mask, so its own |A| and table: the one a run starts in comes first.
    let other = match input.raw.mode {
        crate::config::input::Mode::Vertical => crate::config::input::Mode::Lateral,
        crate::config::input::Mode::Lateral => crate::config::input::Mode::Vertical,
    };
    for mode in [input.raw.mode, other] {
        let a = input.actions_for(mode);
        println!(
            "|A| {:<8} {} = {} of {} (v, z) pairs × {} positions (unmasked {}); Q-table {:.1} MiB in memory (f32)",
            mode.name(),
            a.len(),
            a.mask.pairs.len(),
            a.v.len * a.z.len,
            a.n_pos(),
            a.unmasked_len(),
            crate::config::memory::table_mib(input.states.len(), a.len()),
        );
    }
    println!("Q-table files are compressed (untried entries are zeros: a fresh table is well under 1% of its memory size)");
    println!(
        "memory:  limit {:.0} MiB per Q-table ([memory] max_qtable_mib; physical {:.0} MiB)",
        crate::config::memory::limit_mib(settings.memory.max_qtable_mib),
        crate::config::memory::physical_mib()
    );
    println!("a_max:   {} nm", input.a_max_nm());
    println!("goal:    radius {} nm", input.raw.goal.radius_nm);
    println!(
        "safety:  |v| <= {} mV, z <= {} nm, I <= {} pA",
        settings.safety.max_bias_mV, settings.safety.max_approach_nm, settings.safety.i_max_pA
    );
    let i = &settings.instrument;
    match i.kind {
        crate::config::settings::InstrumentKind::Sim => println!("instrument: simulator (I_max early stop simulated)"),
        crate::config::settings::InstrumentKind::Nanonis => println!(
            "instrument: Nanonis at {}:{} (control {}); I_max {} pA honoured by a software watch of Current.Get every {} ms (Bias.Pulse has no threshold)",
            i.nanonis.host, i.nanonis.port, i.nanonis.control_port, input.raw.vertical.i_max_pA, i.nanonis.poll_ms
        ),
        crate::config::settings::InstrumentKind::Createc => println!(
            "instrument: CreaTec STMAFM ({}, {:?} API, {:?} transport); I_max is NOT a hardware stop (tip-form has no current threshold, docs/createc.md)",
            i.createc.prog_id, i.createc.api, i.createc.transport
        ),
    }
    for w in input.warnings.iter().chain(&settings.warnings()) {
        println!("warning: {w}");
    }
    Ok(())
}
