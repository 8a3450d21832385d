//! The command-line options that describe a run's config (`--config`, `--set`, `--dataset`),
//! shared by `train` and `train crossval`, and the compiled-in default setting.

use detector::config::TrainConfig;

/// The small CPU setting (`configs/cpu-small.toml`), compiled in: what a run without
/// `--config` and `--dataset` uses.
pub const CPU_SMALL: &str = include_str!("../../../configs/cpu-small.toml");

/// The command-line options that describe a config, shared by `train` and `train crossval`:
/// `--config FILE`, `--set KEY=VALUE` (repeatable), `--dataset DIR` and `--splits FILE`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// TOML overlay over the paper's defaults (see configs/). Without --config and --dataset,
    /// configs/cpu-small.toml on the embedded data.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// `key=value` overlays applied last, e.g. --set optim.epochs=10 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Cornell dataset folder (default: the embedded data/cornell-synth).
    #[arg(long)]
    pub dataset: Option<std::path::PathBuf>,
    /// A split file (`cornell-data split --write FILE`) naming every image's fold, used
    /// instead of folds computed from data.split and run.seed (sets data.splits).
    #[arg(long)]
    pub splits: Option<std::path::PathBuf>,
}

impl ConfigArgs {
    /// Whether any of the three options was given.
    pub fn any(&self) -> bool {
        self.config.is_some()
            || !self.set.is_empty()
            || self.dataset.is_some()
            || self.splits.is_some()
    }

    /// The config these options describe: the paper's defaults, then `--config` — or, when
    /// neither it nor `--dataset` is given, [`CPU_SMALL`] on the embedded data — then
    /// `--dataset`, then the caller's own flags (`flags`), then the `--set` overlays, checked
    /// with [`TrainConfig::validate`].
    pub fn resolve(&self, flags: impl FnOnce(&mut TrainConfig)) -> anyhow::Result<TrainConfig> {
        let mut cfg = TrainConfig::default();
        match &self.config {
            Some(p) => cfg = cfg.overlay_file(p)?,
            None if self.dataset.is_none() => {
                cfg = cfg.overlay_toml(CPU_SMALL, "configs/cpu-small.toml")?;
            }
            None => {}
        }
        if let Some(d) = &self.dataset {
            cfg.data.dataset = d.display().to_string();
        }
        if let Some(s) = &self.splits {
            cfg.data.splits = s.display().to_string();
        }
        flags(&mut cfg);
        for s in &self.set {
            cfg = cfg.set(s)?;
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_line_order_defaults_file_dataset_flags_then_set() {
        // Nothing given: cpu-small (ResNet-18 at 320 px) on the embedded data.
        let none = ConfigArgs::default().resolve(|_| {}).unwrap();
        assert_eq!(none.model.net.backbone.depth, r2cnn_model::ResNetDepth::R18);
        assert_eq!((none.data.out_size, none.data.dataset.as_str()), (320, ""));
        // A dataset alone: the paper's defaults on it.
        let ds = ConfigArgs {
            dataset: Some("some/cornell".into()),
            ..ConfigArgs::default()
        };
        let c = ds.resolve(|_| {}).unwrap();
        assert_eq!(c, {
            let mut d = TrainConfig::default();
            d.data.dataset = "some/cornell".into();
            d
        });
        // The caller's flags come after the file, --set after the flags.
        let args = ConfigArgs {
            set: vec!["data.fold=4".into()],
            ..ds.clone()
        };
        let c = args.resolve(|c| c.data.fold = 2).unwrap();
        assert_eq!(c.data.fold, 4);
        let c = ds.resolve(|c| c.data.fold = 2).unwrap();
        assert_eq!(c.data.fold, 2);
        // The result is validated; a missing file names itself.
        let e = ds.resolve(|c| c.data.fold = 9).unwrap_err().to_string();
        assert!(e.contains("data.fold 9 is out of range"), "{e}");
        let missing = ConfigArgs {
            config: Some("no/such.toml".into()),
            ..ConfigArgs::default()
        };
        let e = format!("{:#}", missing.resolve(|_| {}).unwrap_err());
        assert!(e.starts_with("reading no/such.toml"), "{e}");
        assert!(!ConfigArgs::default().any() && ds.any() && missing.any());
    }
}
