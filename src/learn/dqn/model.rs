//! The model file: a trained network with the config it was trained under, its format checks
//! and the errors of loading one.

use super::*;

/// The model file: a msgpack map of the magic, the hash and the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct ModelFile {
    magic: String,
    hash: String,
    model: Model,
}

/// Why a model file was refused.
#[derive(Debug, Error)]
pub enum ModelError {
    #[error("not a uwhunt model file: {0}")]
    Foreign(String),
    #[error("model format version {found} is not the supported {MODEL_FORMAT_VERSION}")]
    Version { found: u32 },
    #[error("model content hash mismatch: the file says {stored}, its content hashes to {actual}")]
    Hash { stored: String, actual: String },
    #[error("the model was trained for {model} UUVs, the config has scenario.num_uuvs = {config}")]
    NumUuvs { model: u32, config: u32 },
    #[error("the model's network does not fit its observation: {0}")]
    Shape(String),
    #[error("policy.hunters = \"dqn\" needs a trained model (--model FILE, from `uwhunt train`)")]
    Missing,
    #[error(
        "policy.hunters or policy.target = \"external\": driven from outside (the Python package's environment); a run of them is replayed from its recording, not simulated"
    )]
    External,
    #[error(
        "policy.target = \"dqn\" needs a model with a target network (--model FILE, from `uwhunt train --set policy.target=dqn`)"
    )]
    MissingTarget,
}

impl Model {
    /// The model of a learner's network after training under `cfg`.
    pub fn from_training(cfg: &Config, net: &Mlp<f32>, episodes_trained: u32) -> Model {
        Model::from_training_with_target(cfg, net, None, episodes_trained)
    }

    /// The model of the hunters' network and, when the target learned too, the target's.
    pub fn from_training_with_target(
        cfg: &Config,
        net: &Mlp<f32>,
        target_net: Option<&Mlp<f32>>,
        episodes_trained: u32,
    ) -> Model {
        Model {
            format_version: MODEL_FORMAT_VERSION,
            program_version: crate::msg::PROGRAM_VERSION.to_string(),
            observation: cfg.dqn.observation,
            num_uuvs: cfg.scenario.num_uuvs,
            age_scale_s: cfg.dqn.age_scale_s,
            uuv_position_scale_m: cfg.dqn.uuv_position_scale_m,
            agent_id: cfg.dqn.agent_id,
            shield: Shield::of(cfg),
            episodes_trained,
            config_toml: cfg.to_canonical_toml(),
            net: net.clone(),
            target_net: target_net.cloned(),
        }
    }

    /// The content hash: 16 hex digits of FNV-1a 64 over the model's msgpack bytes.
    pub fn hash(&self) -> String {
        let bytes = rmp_serde::to_vec_named(self).expect("a model always serialises");
        format!("{:016x}", crate::config::fnv1a64(&bytes))
    }

    /// The file bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let f = ModelFile {
            magic: MODEL_MAGIC.to_string(),
            hash: self.hash(),
            model: self.clone(),
        };
        rmp_serde::to_vec_named(&f).expect("a model always serialises")
    }

    /// Parses and checks a model file (magic, version, hash, shapes).
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, ModelError> {
        let f: ModelFile =
            rmp_serde::from_slice(bytes).map_err(|e| ModelError::Foreign(e.to_string()))?;
        if f.magic != MODEL_MAGIC {
            return Err(ModelError::Foreign(format!("magic {:?}", f.magic)));
        }
        if !(1..=MODEL_FORMAT_VERSION).contains(&f.model.format_version) {
            return Err(ModelError::Version {
                found: f.model.format_version,
            });
        }
        let actual = f.model.hash();
        if actual != f.hash {
            return Err(ModelError::Hash {
                stored: f.hash,
                actual,
            });
        }
        let model = f.model.upgraded()?;
        model.check_shape()?;
        Ok(model)
    }

    /// The model in the current format: a version-1 model (weights output-major, trained with
    /// the arithmetic before fma) gets its weights transposed to input-major, which keeps the
    /// network it is; its hash is then the converted model's. Greedy actions computed from it
    /// now may differ from those of the program that trained it where two Q-values were within
    /// rounding of each other.
    pub fn upgraded(mut self) -> Result<Model, ModelError> {
        if self.format_version == 1 && self.target_net.is_some() {
            return Err(ModelError::Shape(
                "a format-1 model cannot hold a target network".into(),
            ));
        }
        if self.format_version == 1 {
            for (i, l) in self.net.layers.iter_mut().enumerate() {
                if l.w.len() != l.inputs * l.outputs {
                    return Err(ModelError::Shape(format!("layer {i} has the wrong size")));
                }
                let mut w = vec![0.0f32; l.w.len()];
                for o in 0..l.outputs {
                    for k in 0..l.inputs {
                        w[k * l.outputs + o] = l.w[o * l.inputs + k];
                    }
                }
                l.w = w;
            }
            self.format_version = MODEL_FORMAT_VERSION;
        }
        Ok(self)
    }

    fn check_shape(&self) -> Result<(), ModelError> {
        let m = self.num_uuvs as usize;
        Self::check_net(&self.net, input_len(self.observation, m, self.agent_id))?;
        if let Some(t) = &self.target_net {
            Self::check_net(t, observation_len(self.observation, m))
                .map_err(|e| ModelError::Shape(format!("target network: {e}")))?;
        }
        if !(self.age_scale_s.is_finite() && self.age_scale_s > 0.0) {
            return Err(ModelError::Shape("age_scale_s must be > 0".into()));
        }
        if !(self.uuv_position_scale_m.is_finite() && self.uuv_position_scale_m >= 0.0) {
            return Err(ModelError::Shape(
                "uuv_position_scale_m must be >= 0".into(),
            ));
        }
        Ok(())
    }

    fn check_net(net: &Mlp<f32>, want: usize) -> Result<(), ModelError> {
        let layers = &net.layers;
        if layers.is_empty() {
            return Err(ModelError::Shape("no layers".into()));
        }
        if layers[0].inputs != want {
            return Err(ModelError::Shape(format!(
                "{} inputs, the observation has {want}",
                layers[0].inputs
            )));
        }
        for (i, l) in layers.iter().enumerate() {
            if l.w.len() != l.inputs * l.outputs || l.b.len() != l.outputs {
                return Err(ModelError::Shape(format!("layer {i} has the wrong size")));
            }
            if i > 0 && layers[i - 1].outputs != l.inputs {
                return Err(ModelError::Shape(format!(
                    "layer {i} does not fit layer {}",
                    i - 1
                )));
            }
            if l.w.iter().chain(&l.b).any(|v| !v.is_finite()) {
                return Err(ModelError::Shape(format!(
                    "layer {i} holds a NaN or infinity"
                )));
            }
        }
        if net.outputs() != NUM_ACTIONS {
            return Err(ModelError::Shape(format!(
                "{} outputs, there are {NUM_ACTIONS} actions",
                net.outputs()
            )));
        }
        Ok(())
    }

    /// Whether the model can drive the hunters of `cfg`.
    pub fn check_compatible(&self, cfg: &Config) -> Result<(), ModelError> {
        if self.num_uuvs != cfg.scenario.num_uuvs {
            return Err(ModelError::NumUuvs {
                model: self.num_uuvs,
                config: cfg.scenario.num_uuvs,
            });
        }
        Ok(())
    }
}
