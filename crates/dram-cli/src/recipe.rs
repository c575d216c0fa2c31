//! `--recipe NAME` of `dram train` and `dram table`: a named set of training
//! options that was measured together, and the frame rate it was measured at.
//!
//! A recipe is expanded into ordinary command-line options before the
//! command line is parsed for good, so every value goes through the same
//! parser and checks as when it is typed: an option the user gives
//! explicitly wins over the recipe's value, and every other option of the
//! recipe is appended. The command then refuses sessions at another frame
//! rate (the recipes' figures do not carry over: see the README's "Re-run on
//! a later VM"). A layer of the tool only: nothing depends on it.

use clap::ArgMatches;
use clap::parser::ValueSource;
use std::ffi::OsString;

/// One recipe: its name, the frame rate its figures were
/// measured at and its options as `(clap argument id, value)`; a value of
/// `"true"` stands for a flag without a value.
#[derive(Debug)]
pub(crate) struct Recipe {
    pub(crate) name: &'static str,
    pub(crate) fps: f64,
    pub(crate) options: &'static [(&'static str, &'static str)],
}

/// The options `react` and `react-one-step` share.
macro_rules! react_options {
    ($($offset:expr)?) => {
        &[
            ("input_noise", "10"),
            $(("input_offset", $offset),)?
            ("monadic_weight", "1"),
            ("delta_weight", "1.2"),
            ("delta_outside_reactions", "true"),
            ("reaction_weight", "nod=40,posture_shift=70"),
            ("ema", "0.995"),
            // Train the whole budget and keep the best epoch: with these options
            // the LSTMs that read their own pose pass a validation peak over
            // their first 5-15 epochs (`dram table`: 3 and 4 of 40 kept).
            ("patience", "1000"),
        ]
    };
}

/// Every recipe (`--recipe` accepts their names).
/// `react`: an avatar that reacts to its interlocutor and runs freely
/// (issue 9; the README's "Re-run on a later VM"). `react-one-step`: the
/// same without the offset on the previous pose, for forecasts one step
/// from a recorded or live history (the README's "The dyadic network
/// reads a shifted `zm`": teacher-forced twice as close, free running a
/// little further off).
pub(crate) const RECIPES: &[Recipe] = &[
    Recipe { name: "react", fps: 30.0, options: react_options!("3") },
    Recipe { name: "react-one-step", fps: 30.0, options: react_options!() },
];

/// The help of `--recipe` (`dram train` and `dram table`).
pub(crate) const HELP: &str = "A measured set of training options (react: an avatar that reacts to its interlocutor and runs \
    freely, at 30 fps: --input-noise 10 --input-offset 3 --monadic-weight 1 --delta-weight 1.2 --delta-outside-reactions \
    --reaction-weight nod=40,posture_shift=70 --ema 0.995 --patience 1000; react-one-step: the same for forecasts one \
    step from a recorded or live pose, at 30 fps: --input-noise 10 --monadic-weight 1 --delta-weight 1.2 \
    --delta-outside-reactions --reaction-weight nod=40,posture_shift=70 --ema 0.995 --patience 1000). Options given on \
    the command line win over the recipe's; sessions at another frame rate are refused.";

/// The recipe called `name`.
pub(crate) fn find(name: &str) -> Option<&'static Recipe> {
    RECIPES.iter().find(|r| r.name == name)
}

/// `input_noise` -> `--input-noise`.
fn flag(id: &str) -> String {
    format!("--{}", id.replace('_', "-"))
}

impl Recipe {
    /// The recipe's options as one would type them.
    pub(crate) fn command_line(&self) -> String {
        self.options
            .iter()
            .map(|(id, v)| if *v == "true" { flag(id) } else { format!("{} {v}", flag(id)) })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// An error unless the sessions' frame rate `fps` is the recipe's.
    /// `what` names the sessions (a directory).
    pub(crate) fn check_fps(&self, fps: f64, what: &str) -> Result<(), String> {
        if (fps - self.fps).abs() <= 1e-9 {
            return Ok(());
        }
        Err(format!(
            "--recipe {}: its figures were measured on sessions at {} fps, but {what} is at {fps} fps (its meta.json); \
             import the dataset again with `dram import ... --fps {}`, or give the options without --recipe to train at {fps} fps: {}",
            self.name,
            self.fps,
            self.fps,
            self.command_line()
        ))
    }
}

/// What [`expand`] did: the recipe, the options it appended and those the
/// command line gave itself.
#[derive(Debug, PartialEq)]
pub(crate) struct Expanded {
    pub(crate) recipe: &'static str,
    pub(crate) added: Vec<String>,
    pub(crate) kept: Vec<String>,
}

/// Appends to `argv` the options of the recipe named on the command line
/// `matches` was parsed from (of its `train` or `table` sub-command), but
/// those the command line sets itself; `None` without `--recipe`.
pub(crate) fn expand(argv: &mut Vec<OsString>, matches: &ArgMatches) -> Option<Expanded> {
    let (_, sub) = matches.subcommand().filter(|(name, _)| *name == "train" || *name == "table")?;
    let name = sub.get_one::<String>("recipe")?;
    // The parser only accepts the names of RECIPES.
    let recipe = find(name)?;
    let mut out = Expanded { recipe: recipe.name, added: Vec::new(), kept: Vec::new() };
    for (id, value) in recipe.options {
        if sub.value_source(id) == Some(ValueSource::CommandLine) {
            out.kept.push(flag(id));
            continue;
        }
        argv.push(flag(id).into());
        if *value == "true" {
            out.added.push(flag(id));
        } else {
            argv.push((*value).into());
            out.added.push(format!("{} {value}", flag(id)));
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, FromArgMatches};

    fn expand_args(args: &[&str]) -> (Vec<OsString>, Option<Expanded>) {
        let mut argv: Vec<OsString> = args.iter().map(OsString::from).collect();
        let m = crate::Cli::command().try_get_matches_from(&argv).unwrap();
        let e = expand(&mut argv, &m);
        (argv, e)
    }

    #[test]
    fn every_option_of_every_recipe_exists_in_train_and_table() {
        let cmd = crate::Cli::command();
        for sub in ["train", "table"] {
            let c = cmd.find_subcommand(sub).unwrap();
            for r in RECIPES {
                assert!(r.fps > 0.0);
                for (id, _) in r.options {
                    let arg = c.get_arguments().find(|a| a.get_id() == *id);
                    assert!(arg.is_some(), "{sub} has no option {id} of recipe {}", r.name);
                    assert_eq!(arg.unwrap().get_long().map(|l| format!("--{l}")), Some(flag(id)));
                }
            }
        }
    }

    #[test]
    fn the_recipe_fills_what_the_command_line_leaves_and_the_command_line_wins() {
        let base = ["dram", "train", "--sessions", "d", "--kind", "dram", "--out", "m.st", "--recipe", "react"];
        let (argv, e) = expand_args(&[&base[..], &["--input-offset", "2", "--ema=0.99"]].concat());
        let e = e.unwrap();
        assert_eq!(e.recipe, "react");
        assert_eq!(e.kept, vec!["--input-offset", "--ema"]);
        assert_eq!(
            e.added,
            vec![
                "--input-noise 10",
                "--monadic-weight 1",
                "--delta-weight 1.2",
                "--delta-outside-reactions",
                "--reaction-weight nod=40,posture_shift=70",
                "--patience 1000"
            ]
        );
        // The expanded command line parses, to the recipe's values where it
        // was silent and the user's where not.
        let cli = crate::Cli::from_arg_matches(&crate::Cli::command().try_get_matches_from(&argv).unwrap()).unwrap();
        let crate::Cmd::Train(a) = cli.cmd else { panic!("not train") };
        assert_eq!(
            (a.input_noise, a.input_offset, a.monadic_weight, a.delta_weight, a.ema),
            (10.0, 2.0, 1.0, 1.2, 0.99)
        );
        assert!(a.delta_outside_reactions);
        assert_eq!(a.patience, 1000);
        assert_eq!(a.reaction_weight, "nod=40,posture_shift=70");
        assert_eq!(a.recipe.as_deref(), Some("react"));
    }

    /// `react-one-step` is `react` without the offset on the previous pose.
    #[test]
    fn react_one_step_is_react_without_the_offset() {
        let (react, one) = (find("react").unwrap(), find("react-one-step").unwrap());
        let without: Vec<_> = react.options.iter().filter(|(id, _)| *id != "input_offset").collect();
        assert_eq!(one.options.iter().collect::<Vec<_>>(), without);
        assert_eq!((one.fps, react.fps), (30.0, 30.0));
        let base =
            ["dram", "train", "--sessions", "d", "--kind", "dram", "--out", "m.st", "--recipe", "react-one-step"];
        let (argv, e) = expand_args(&base);
        assert_eq!(e.unwrap().recipe, "react-one-step");
        let cli = crate::Cli::from_arg_matches(&crate::Cli::command().try_get_matches_from(&argv).unwrap()).unwrap();
        let crate::Cmd::Train(a) = cli.cmd else { panic!("not train") };
        assert_eq!((a.input_noise, a.input_offset, a.delta_weight, a.ema, a.patience), (10.0, 0.0, 1.2, 0.995, 1000));
    }

    #[test]
    fn table_expands_too_and_nothing_happens_without_a_recipe() {
        let (argv, e) = expand_args(&["dram", "table", "--data", "d", "--out", "t", "--recipe", "react"]);
        assert_eq!(e.unwrap().added.len(), RECIPES[0].options.len());
        let cli = crate::Cli::from_arg_matches(&crate::Cli::command().try_get_matches_from(&argv).unwrap()).unwrap();
        let crate::Cmd::Table(a) = cli.cmd else { panic!("not table") };
        assert_eq!((a.input_noise, a.input_offset, a.ema, a.patience), (10.0, 3.0, 0.995, 1000));
        let plain = ["dram", "train", "--sessions", "d", "--kind", "dram", "--out", "m.st"];
        let (argv, e) = expand_args(&plain);
        assert!(e.is_none());
        assert_eq!(argv.len(), plain.len());
        let unknown = crate::Cli::command().try_get_matches_from([&plain[..], &["--recipe", "nope"]].concat());
        assert_eq!(unknown.unwrap_err().kind(), clap::error::ErrorKind::InvalidValue);
    }

    #[test]
    fn the_help_of_recipe_spells_out_every_recipe() {
        let cmd = crate::Cli::command();
        for sub in ["train", "table"] {
            let c = cmd.find_subcommand(sub).unwrap();
            let help = c.get_arguments().find(|a| a.get_id() == "recipe").unwrap().get_help().unwrap().to_string();
            let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
            for r in RECIPES {
                // Each recipe's entry runs from its name to a semicolon (the
                // next recipe follows) or a parenthesis (the last), gives its
                // frame rate and ends with its options.
                let from = &help[help.find(&format!("{}:", r.name)).unwrap_or_else(|| panic!("{help}"))..];
                let entry = &from[..from.find([';', ')']).unwrap()];
                assert!(entry.contains(&format!("at {} fps", r.fps)), "{sub}: {entry:?}");
                assert!(
                    entry.ends_with(&r.command_line()),
                    "{sub} --recipe help: {entry:?} lacks {}",
                    r.command_line()
                );
            }
        }
    }

    #[test]
    fn the_frame_rate_is_checked_and_the_error_says_what_to_do() {
        let r = find("react").unwrap();
        assert!(r.check_fps(30.0, "d").is_ok());
        let e = r.check_fps(90.0, "data/sessions/take1").unwrap_err();
        assert!(e.contains("at 30 fps, but data/sessions/take1 is at 90 fps"), "{e}");
        assert!(e.contains("dram import ... --fps 30"), "{e}");
        assert!(e.contains("--input-noise 10 --input-offset 3"), "{e}");
        assert!(e.ends_with("--ema 0.995 --patience 1000"), "{e}");
    }
}
