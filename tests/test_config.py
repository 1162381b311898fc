"""The typed configuration: paper defaults, file loading, overrides, errors naming the field."""

from __future__ import annotations

import json
import math

import pytest

from common.config import ConfigError, SSAGConfig, load_config


def test_defaults_are_the_papers_values():
    c = SSAGConfig()
    assert (c.env.sensor.width, c.env.sensor.height) == (640, 480)  # §4.1
    assert c.env.sensor.hfov_deg == 79.0 and c.env.sensor.camera_height == 0.88  # §4.1
    assert (c.env.sensor.min_depth, c.env.sensor.max_depth) == (0.5, 5.0)  # habitat
    assert c.env.task.max_steps == 500 and c.env.task.success_distance == 1.0  # §4.1
    assert c.env.agent.forward_step == 0.25 and c.env.agent.turn_deg == 30.0  # §4.2
    assert c.env.agent.radius == 0.18
    assert c.env.detector.confidence_threshold == 0.9  # §4.1
    assert c.world.resolution == 0.05  # §4.1
    assert c.env.reward.distance_coef == 0.1 and c.env.reward.time_penalty == 0.01  # Eq. 10


def test_focal_length_from_hfov():
    s = SSAGConfig().env.sensor
    assert math.isclose(s.focal_px, 320.0 / math.tan(math.radians(39.5)))


@pytest.mark.parametrize(
    "override, field",
    [
        ("env.sensor.hfov_deg=-3", "env.sensor.hfov_deg"),
        ("env.task.max_steps=0", "env.task.max_steps"),
        ("world.resolution=abc", "world.resolution"),
        ("env.noise.bogus=1", "env.noise.bogus"),
        ("env.detector.confidence_threshold=1.5", "env.detector.confidence_threshold"),
        ("env.noise.preset=medium", "env.noise.preset"),
    ],
)
def test_bad_values_fail_naming_the_field(override, field):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[override])
    assert field in str(e.value)


def test_cross_field_checks_name_the_section():
    with pytest.raises(ConfigError, match="env.sensor"):
        load_config(overrides=["env.sensor.min_depth=6"])
    with pytest.raises(ConfigError, match="world.splits"):
        load_config(overrides=["world.splits.train=0.9", "world.splits.val=0.2"])


def test_noise_presets_fill_unset_fields_only():
    off = load_config(overrides=["env.noise.preset=off"]).env.noise
    assert off.forward_std == 0 and off.pose_xy_std == 0 and off.turn_std_deg == 0
    strong = load_config(overrides=["env.noise.preset=strong", "env.noise.forward_std=0.07"])
    assert strong.env.noise.forward_std == 0.07  # explicit value wins
    assert strong.env.noise.turn_std_deg == 4.0  # from the preset
    assert load_config(overrides=["env.detector.preset=off"]).env.detector.enabled is False


def test_json_and_toml_files(tmp_path):
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"env": {"task": {"max_steps": 300}}}))
    assert load_config(j).env.task.max_steps == 300
    t = tmp_path / "c.toml"
    t.write_text("[env.sensor]\nwidth = 160\nheight = 120\n")
    c = load_config(t, overrides=["env.sensor.width=320"])
    assert (c.env.sensor.width, c.env.sensor.height) == (320, 120)


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("bad.json", "{not json", "not valid JSON"),
        ("bad.toml", "a = = 1", "not valid TOML"),
        ("list.json", "[1, 2]", "top level"),
        ("c.yaml", "a: 1", "unknown format"),
    ],
)
def test_bad_files_fail_naming_the_file(tmp_path, name, text, message):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ConfigError, match=message) as e:
        load_config(p)
    assert name in str(e.value)


def test_missing_file_and_bad_override_syntax(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.json")
    with pytest.raises(ConfigError, match="dotted.key=value"):
        load_config(overrides=["env.task.max_steps"])
    with pytest.raises(ConfigError, match="is a value"):
        load_config(overrides=["seed=1", "seed.x=2"])


def test_config_is_frozen():
    c = SSAGConfig()
    with pytest.raises(Exception):  # noqa: B017 - pydantic raises ValidationError
        c.env.task.max_steps = 3  # type: ignore[misc]


@pytest.mark.parametrize("override, field", [
    ("goals.ltg_reached=0", "goals.ltg_reached"),
    ("goals.retire_radius=-1", "goals.retire_radius"),
    ("goals.verify_turn_slack=-1", "goals.verify_turn_slack"),
    ("services.env_seed_stride=0", "services.env_seed_stride"),
    ("agents.oracle_path.heading_bins=1", "agents.oracle_path.heading_bins"),
    ("agents.long_episode_candidates=0", "agents.long_episode_candidates"),
])
def test_agent_settings_are_validated_naming_the_field(override, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_config(overrides=[override])


def test_agent_settings_keep_their_former_values():
    """The settings that were class attributes and literals in common/agents/ (issue 12)."""
    cfg = load_config()
    g = cfg.goals
    assert (g.ltg_reached, g.random_radius, g.frontier_min_distance, g.retire_radius,
            g.verify_turn_slack) == (0.5, 8.0, 1.0, 1.0, 6)
    assert (cfg.services.env_seed_stride, cfg.services.actor_seed_stride) == (7919, 1000)
    o = cfg.agents.oracle_path
    assert (o.heading_bins, o.step_samples, o.step_first_sample, o.turn_tie_break) == (
        72, 5, 0.05, 1e-3)
