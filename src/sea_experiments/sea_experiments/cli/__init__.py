"""Command-line entry points of sea_experiments (``ros2 run sea_experiments ...``); no rclpy."""

from __future__ import annotations

import textwrap

from sea_experiments.experiments import EXPERIMENTS
from sea_plant_sim.params import PROFILE_DIR, available_profiles


def _profile_summary(name: str) -> str:
    """First sentence of the profile file's heading comment (``# Profile NAME: ...``)."""
    prefix = f'# Profile {name}:'
    words: list[str] = []
    for line in (PROFILE_DIR / f'{name}.yaml').read_text().splitlines():
        if not line.startswith('#') or (not words and not line.startswith(prefix)):
            break
        words.append(line.removeprefix(prefix).lstrip('#').strip())
        if words[-1].endswith('.'):
            break
    return ' '.join(words)


def catalogue() -> str:
    """``--help`` text listing the experiments and the plant profiles with one line each."""
    def table(rows: list[tuple[str, str]]) -> list[str]:
        width = max(len(name) for name, _ in rows) + 2
        return [textwrap.fill(text, 92, initial_indent=f'  {name:<{width}}',
                              subsequent_indent=' ' * (width + 2)) for name, text in rows]

    experiments = [(name, d.summary) for name, d in EXPERIMENTS.items()]
    profiles = [(name, _profile_summary(name)) for name in available_profiles()]
    return '\n'.join(['experiments:', *table(experiments), '',
                      'plant profiles (--profile, or the path of a profile YAML):',
                      *table(profiles)])
