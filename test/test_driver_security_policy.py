"""The SROS2 policy (security/sea_bench.policy.xml) grants what the contract needs, and
the motor command and the driver reset to nobody else.

The policy cannot be enforced here (the PyPI wheels carry no DDS security plugins or
``ros2 security``); this checks its content against the contract's topic table.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from sea_msgs_py import contract

POLICY = Path(__file__).resolve().parents[1] / 'security' / 'sea_bench.policy.xml'


def grants() -> dict[str, dict[str, set[str]]]:
    """enclave node -> {'publish'|'subscribe'|'reply'|'request': absolute names}."""
    root = ET.parse(POLICY).getroot()
    assert root.tag == 'policy' and root.get('version') == '0.2.0'
    out: dict[str, dict[str, set[str]]] = {}
    for enclave in root.iter('enclave'):
        for profile in enclave.iter('profile'):
            node = profile.get('node')
            assert enclave.get('path') == f'/sea_bench/{node}'
            rights = out.setdefault(node, {})
            for group, item in (('topics', 'topic'), ('services', 'service')):
                for block in profile.findall(group):
                    for kind, value in block.attrib.items():
                        assert value == 'ALLOW'
                        for name in block.findall(item):
                            text = name.text.strip()
                            text = text.replace('~/', f'{node}/')
                            rights.setdefault(kind, set()).add('/' + text.lstrip('/'))
    return out


def test_every_contract_topic_may_be_published_by_its_contract_publisher():
    g = grants()
    for topic in contract.TOPICS:
        named = [n for n in g if re.search(rf'\b{n}\b', topic.publisher)]
        assert named, f'{topic.name}: no enclave for publisher {topic.publisher!r}'
        for node in named:
            assert topic.name in g[node].get('publish', set()), (topic.name, node)


def test_only_the_owners_write_the_motor_command_and_only_the_driver_the_amplifier():
    g = grants()
    writers = {n for n, r in g.items() if contract.TOPIC_MOTOR_COMMAND in r.get('publish', ())}
    assert writers == {'torque_controller', 'sequencer'}
    amplifier = {n for n, r in g.items() if contract.TOPIC_RAW_COMMAND in r.get('publish', ())}
    assert amplifier == {'hw_driver'}
    assert not g['operator'].get('publish', set()) - {'/rosout', '/parameter_events'}


def test_the_reset_is_served_by_the_driver_and_called_by_sequencer_and_operator():
    g = grants()
    servers = {n for n, r in g.items() if contract.SERVICE_DRIVER_RESET in r.get('reply', ())}
    callers = {n for n, r in g.items() if contract.SERVICE_DRIVER_RESET in r.get('request', ())}
    assert servers == {'hw_driver'}
    assert callers == {'sequencer', 'operator'}
    # the controller's gains: only the sequencer may set them
    setters = {n for n, r in g.items()
               if '/torque_controller/set_parameters' in r.get('request', ())}
    assert setters == {'sequencer'}
