"""The files older versions of the package wrote, read today: what each lacks and how it reads.

The committed files stay the bytes they were written as: a run's ``final.json`` records the sha256
of its ``config.json``, and the runs, the notebooks and ``data/README.md`` name the demonstration
sets as they are, so rather than rewrite them the package reads them through this module:

- ``data/demos/*/metadata.json`` of the sets made before ``metadata_sha256`` existed (NAVIGATION's,
  MAZE2D's and FETCH's paper-layout sets): their metadata's hash is recorded here
  (``LEGACY_METADATA_SHA256``), so that ``demo_format.load_demos`` checks their ``params`` and every
  other entry as it checks a newer set's;
- ``config.json`` of runs without sections (their settings named flat, ``FLAT_NAMES``) or from before
  a setting existed (``fill_unrecorded``: ``policy.obs_stats_update``, ``proximity.step_penalty``,
  ``marker_noise``, ``discriminator.inputs``): ``experiments.config_from_json`` reads them as what
  they ran;
- ``final.json`` without ``config_sha256``: it belongs to its ``config.json`` where the two name the
  same task, method, seed and knob value (``final_matches``; ``experiments.run_is_finished``).
"""

from __future__ import annotations

from typing import Any

from goalprox_tutorial.config import DISCRIMINATOR_METHODS, PolicyConfig, TrainConfig
from goalprox_tutorial.presets import TASK_DEFAULTS
from goalprox_tutorial.tasks import get_task

# metadata_sha256 of the sets committed under data/demos whose metadata.json has no metadata_sha256 entry,
# by the first 16 hex digits of their arrays' sha256: their params (and every other entry) are checked all the same
LEGACY_METADATA_SHA256 = {
    "75de2be4424894ec": "40992f8a8a20920f6d76d7ca6ea30e146c05d1abf092a26165fef1686d51415c",  # fetch_pick_noise1.0
    "7b4dea1467a2c2b0": "dbeef02ac99bde621ad11abd4db430aa5691fc8fd2d367ea88b16a0a69329686",  # fetch_push_noise1.0
    "d7c69bdceb8b2a82": "4924baffb55f64a237004ac2f3f5b812f894e823ea902566f891af96a0daf2dc",  # maze2d_cov0.25
    "8418b6d120042544": "83a9b0359d624d9970076433608f31e980df91657495d3aebc7413cd469603f3",  # maze2d_cov0.5
    "38a530c97ff829f0": "7eceb2628631b7997932d31ee8c4b7f4b7d8928c05c1519a6ab32dda3d996c8b",  # maze2d_cov0.75
    "8d9fed411f3c7684": "f31d771f14158567fef868064c911e8c7a538eba8e321d27523547463bcea3c0",  # maze2d_cov1.0
    "f0a6c1e9678b8afa": "5b01ef974ac35e89440da6ef3907fa435d5904676a6c9be33fc0b22e5735e2d1",  # navigation_cov0.25
    "51a0105a66125e57": "27eb063ca0656d4b62e99d93050fa855c2296a5ddbd6865b832b65f045f1671c",  # navigation_cov0.5
    "22929636905d48d8": "7ec0c78fd0fcc057e6890ff966802fa0e73f276275355856f94ff1a4b902ca1e",  # navigation_cov0.75
    "1d63b5ea911b45c1": "b4402e323275dab4d0002872c5c3ea2c27a294fd45cbb48566f369353821087a",  # navigation_cov1.0
}


def recorded_metadata_sha256(metadata: dict[str, Any]) -> str | None:
    """The ``metadata_sha256`` a demonstration set's metadata records, or for a committed set from
    before the entry, ``LEGACY_METADATA_SHA256``'s; None for any other set without it (unchecked)."""
    return metadata.get("metadata_sha256", LEGACY_METADATA_SHA256.get(str(metadata["sha256"])[:16]))


# The flat names that config.json files without sections use -> section.field
FLAT_NAMES = {
    "encoder": "policy.encoder",
    "shared_encoder": "policy.shared_encoder",
    "policy_heads": "policy.heads",
    "normalize_obs": "policy.normalize_obs",
    "proximity_encoder": ("proximity.encoder", "discriminator.encoder", "bco.inverse_encoder"),
    "proximity_head": "proximity.head",
    "proximity_lr": "proximity.lr",
    "proximity_batch_size": "proximity.batch_size",
    "proximity_loss": "proximity.loss",
    "proximity_action_input": "proximity.action_input",
    "proximity_update_first": "reward_update_first",
    "clip_proximity": "proximity.clip",
    "discriminator_lr": "discriminator.lr",
    "discriminator_batch_size": "discriminator.batch_size",
    "spectral_norm": "discriminator.spectral_norm",
    **{
        name: f"proximity.{name}"
        for name in (
            "ensemble_size",
            "pretrain_epochs",
            "online_update",
            "online_samples",
            "agent_buffer_size",
            "agent_data",
            "agent_sample_replacement",
            "delta",
            "label_kind",
            "uncertainty_coef",
            "uncertainty_unbiased",
        )
    },
    **{f"bc_{name}": f"bc.{name}" for name in ("lr", "batch_size", "validation_fraction", "patience", "max_epochs")},
    **{f"bco_{name}": f"bco.{name}" for name in ("pre_steps", "alpha", "inverse_lr", "inverse_batch_size")},
    **{f"sqil_{name}": f"sqil.{name}" for name in ("lr", "batch_size", "temperature", "buffer_size", "target_tau")},
}


def dotted_names(name: str) -> tuple[str, ...]:
    """Today's dotted names of a ``config.json`` entry outside the sections: a flat name's
    ``section.field`` (``proximity_encoder``: three of them), any other name as it is."""
    targets = FLAT_NAMES.get(name, name)
    return (targets,) if isinstance(targets, str) else targets


def implied_settings(saved: dict[str, Any], flat: dict[str, Any]) -> dict[str, Any]:
    """What a ``config.json`` records without naming it, of its ``flat`` settings: a file without
    a sqil section records SQIL's discount only as ppo.gamma."""
    return {"sqil.gamma": flat["ppo.gamma"]} if "sqil" not in saved and "ppo.gamma" in flat else {}


def fill_unrecorded(values: dict[str, Any], recorded: dict[str, Any]) -> None:
    """Give ``values`` (``TrainConfig.from_dict``'s layout, with ``settings_of``) the settings its
    ``config.json`` did not record because they did not exist yet, as those runs ran (``recorded``:
    the file's ``experiments.recorded_settings``):

    - ``policy.obs_stats_update``: "after_update" (the order of the versions just before the setting
      existed; earlier files cannot be told apart) where ``policy.normalize_obs`` is on, and
      today's default where it is off (no statistics, so the order cannot matter: the migration
      invents no difference);
    - ``proximity.step_penalty``: 0, as every run before it had;
    - ANT REACH's ``marker_noise``: True (the noise was on the goal marker too);
    - ``discriminator.inputs``: a GAIfO-s, GAIfO or GAIL file's as what its D read, "expert" (states
      standardised by the expert's statistics) where ``discriminator.standardize_inputs``, the field
      it replaced, was true, else "raw"; another method's (D does not enter it) as its task's default.
    """
    if values["policy"].get("normalize_obs", PolicyConfig.normalize_obs):
        values["policy"].setdefault("obs_stats_update", "after_update")
    values["proximity"].setdefault("step_penalty", 0.0)
    if values["settings_of"] == "ant_reach":
        values.setdefault("marker_noise", True)
    if "inputs" not in values["discriminator"]:
        standardized = recorded.get("discriminator.standardize_inputs", False)
        if standardized or values.get("method", TrainConfig.method) in DISCRIMINATOR_METHODS:
            values["discriminator"]["inputs"] = "expert" if standardized else "raw"
        else:
            task_default = TASK_DEFAULTS.get(values["settings_of"], {}).get("discriminator", {})
            values["discriminator"]["inputs"] = task_default.get("inputs", "raw")


def final_matches(final: dict[str, Any], config: dict[str, Any]) -> bool:
    """Whether a ``final.json`` without ``config_sha256`` belongs to ``config`` (its run's
    ``config.json``): the same task, method, seed and knob value."""
    knob = get_task(config["task"]).knob
    return all(final.get(key) == config.get(key) for key in ("task", "method", "seed", knob))
