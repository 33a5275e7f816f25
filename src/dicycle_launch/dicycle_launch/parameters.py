"""A run's effective parameters: the graph file, the command line's overrides, strict checks
of every section, name and type, and what the launcher adds (token, start gates, run end).
Free of rclpy."""

from __future__ import annotations

import difflib
import json
import secrets

import yaml

from dicycle_common.progress import FLOW_WINDOW

from .specs import SPECS, NodeSpec, node_defaults


def parse_override(text: str):
    """'node.name:=value' -> (node, name, value) with the value parsed as YAML (the raw text is
    kept where the parameter is a string, so rider_schedule:=0:0 stays '0:0')."""
    if ":=" not in text or "." not in text.split(":=", 1)[0]:
        raise ValueError(f"override {text!r} must look like NODE.NAME:=VALUE")
    key, raw = text.split(":=", 1)
    node, name = key.split(".", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as err:
        raise ValueError(f"override {text!r}: the value is not YAML: {err}") from err
    if (
        node in SPECS
        and isinstance(node_defaults(SPECS[node]).get(name), str)
        and not isinstance(value, str)
    ):
        value = raw
    return node, name, value


def did_you_mean(name, known) -> str:
    match = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_parameters(doc: dict) -> None:
    """Refuse unknown sections and names (naming the close match) and values of the wrong type;
    pass integers given for float parameters on as floats (ROS refuses an int for a double)."""
    for section in doc:
        if section not in SPECS:
            raise ValueError(
                f"unknown node section {section!r}{did_you_mean(section, SPECS)}; "
                f"nodes: {', '.join(SPECS)}"
            )
    for section, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters", {}), dict):
            raise ValueError(f"section {section!r} must hold a 'ros__parameters' mapping")
        extra = set(body) - {"ros__parameters"}
        if extra:
            raise ValueError(
                f"section {section!r}: unknown key(s) {sorted(extra)}; only 'ros__parameters'"
            )
        known = node_defaults(SPECS[section])
        params = body.setdefault("ros__parameters", {})
        for name, value in params.items():
            if name not in known:
                raise ValueError(
                    f"unknown parameter {section}.{name}{did_you_mean(name, known)}; "
                    f"see src/{SPECS[section].package}/config/ for {section}'s parameters"
                )
            params[name] = typed_value(f"{section}.{name}", value, known[name])


def check_rider(doc: dict, names) -> None:
    """Refuse, before t = 0, a rider requirement no node of the run can meet (a lockstep plant
    that waits for a rider torque each period with no rider source declared) and a rider
    profile whose input the plant would refuse (beyond plant.max_rider_torque): measured on
    cf5c450, each stalled for 61.7 s and was blamed on 'no accepted wheel torque'."""
    plant = {**node_defaults(SPECS["plant"]), **doc["plant"]["ros__parameters"]}
    if plant["wait_for_rider"] and plant["mode"] == "lockstep":
        if not str(plant["rider_sources"]).strip():
            raise ValueError(
                "plant.wait_for_rider is true but no rider source is declared "
                "(plant.rider_sources is empty): no node of this run can send the rider torque "
                "each period would wait for; add --with rider_profile, or declare your "
                "publisher's source with -p plant.rider_sources:=NAME"
            )
    if "rider_profile" not in names:
        return
    from dicycle_controller.profiles import Profile, read_csv_table

    v = {**node_defaults(SPECS["rider_profile"]), **doc["rider_profile"]["ros__parameters"]}
    table = read_csv_table(v["csv_file"]) if v["profile"] == "csv" else ()  # ProfileError
    profile = Profile(
        v["profile"], v["amplitude"], v["frequency"], v["f0"], v["f1"], v["sweep_time"],
        v["start"], table,
    )  # fmt: skip
    beyond = profile.first_beyond(plant["max_rider_torque"])
    if beyond is not None:
        what = f"rider_profile.csv_file {v['csv_file']}" if table else "rider_profile.amplitude"
        raise ValueError(
            f"{what}: a rider input of {beyond[1]:g} N·m (pedal {beyond[2]:g} N·m) at t = "
            f"{beyond[0]:g} s is beyond plant.max_rider_torque {plant['max_rider_torque']:g} "
            "N·m: the plant would refuse it (and, waiting for the rider, stall)"
        )


def typed_value(label: str, value, default):
    kind = type(default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is float and isinstance(value, str):  # YAML 1.1 reads 1e12 (no dot) as a string
        try:
            return float(value)
        except ValueError:
            pass
    if (
        kind is bool
        and not isinstance(value, bool)
        or kind is not bool
        and isinstance(value, bool)
        or kind in (int, float, str)
        and not isinstance(value, kind)
    ):
        raise ValueError(
            f"{label} must be a {kind.__name__} like its default {default!r}, got {value!r} "
            f"({type(value).__name__})"
        )
    return value


def effective_parameters(path: str, args, nodes) -> dict:
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh) or {}
    if not isinstance(doc, dict):
        raise ValueError(f"{path} must map node names to sections")
    for spec in nodes:
        doc.setdefault(spec.name, {}).setdefault("ros__parameters", {})
    names = {spec.name for spec in nodes}
    for text in args.p:
        node, name, value = parse_override(text)
        if node not in SPECS:
            raise ValueError(f"override {text!r}: no node {node!r}{did_you_mean(node, SPECS)}")
        if node not in names:
            raise ValueError(
                f"override {text!r}: node {node!r} is not in this run (add it with --with {node})"
            )
        doc[node]["ros__parameters"][name] = value
    check_parameters(doc)
    plant = doc["plant"]["ros__parameters"] if "plant" in names else {}
    if args.mode and "plant" in names:
        plant["mode"] = args.mode
    if args.duration is not None and "plant" in names:
        plant["duration"] = float(args.duration)
    if args.seed is not None:
        for offset, name in enumerate(("frame_imu", "rider_imu")):
            if name in doc:
                doc[name]["ros__parameters"]["seed"] = args.seed * 2 + offset
    if "plant" in names and "controller" in names:
        # the controller then knows when the run is over, however long the shutdown takes
        doc["controller"]["ros__parameters"].setdefault(
            "run_end", float(plant.get("duration", node_defaults(SPECS["plant"])["duration"]))
        )
    if getattr(args, "no_live_tuning", False) and "controller" in names:
        doc["controller"]["ros__parameters"]["live_tuning"] = False
    token = args.token if args.token is not None else secrets.randbelow(2**63 - 2) + 1
    for name in ("plant", "controller"):
        if name in names:
            doc[name]["ros__parameters"].setdefault("command_token", token)
    if "plant" in names:
        plant.setdefault("start_subscribers", sum(reads_state(spec, doc) for spec in nodes))
        if "rider_profile" in names:  # a deterministic external rider in lockstep, declared
            plant.setdefault("wait_for_rider", True)
        declared = (["profile:*", "csv:*"] if "rider_profile" in names else []) + (
            ["foxglove:*"] if "foxglove" in names else []
        )  # a person in Foxglove (bridge_node.py)
        if declared:
            plant.setdefault("rider_sources", ",".join(declared))
        duration = plant.get("duration", node_defaults(SPECS["plant"])["duration"])
        if duration <= 0.0:
            raise ValueError("plant.duration must be > 0 s for a graph run")
        check_rider(doc, names)
    if "recorder" in names:
        doc["recorder"]["ros__parameters"].setdefault(
            "wait_topics", ",".join(topic for spec in nodes for topic in publishes(spec, doc))
        )
        recorded = doc["recorder"]["ros__parameters"].get("topics", "")
        if "plant" in names and (not recorded.strip() or "/state" in recorded.split(",")):
            # lockstep: the loop waits for a recorder that falls behind (dicycle_common.progress)
            plant.setdefault("flow_window", FLOW_WINDOW)
    for spec in nodes:
        if spec.outputs:
            doc[spec.name]["ros__parameters"].setdefault(
                "wait_readers", wait_readers(spec, nodes, doc)
            )
    if "analysis" in names:  # the margins of the loop that runs, from this run's parameters
        doc["analysis"]["ros__parameters"].setdefault(
            "run_parameters",
            json.dumps(
                {n: doc[n]["ros__parameters"] for n in ("plant", "controller") if n in names}
            ),
        )
    for spec in nodes:  # every parameter the node runs with, its defaults included (params.yaml)
        section = doc[spec.name]
        section["ros__parameters"] = {**node_defaults(spec), **section["ros__parameters"]}
    return doc


def subscribes(spec: NodeSpec, doc: dict) -> tuple:
    """The recorded topics this node of the run reads: the analysis node's by its `source`, so the
    run starts only once it is matched (else it may miss the run's start, or a short run whole)."""
    if spec.name == "analysis":
        from dicycle_analysis.sources import SOURCES

        source = {**node_defaults(spec), **doc[spec.name]["ros__parameters"]}.get("source")
        return ("/" + SOURCES[source][0],) if source in SOURCES else ()
    return spec.subscribes


def reads_state(spec: NodeSpec, doc: dict) -> bool:
    """Whether the plant waits for this node's state reader before t = 0."""
    return spec.reads_state or "/state" in subscribes(spec, doc)


def readers_of(topic: str, nodes, doc) -> int:
    """How many nodes of the run read this topic (the recorder: every topic it records)."""
    count = sum(topic in subscribes(spec, doc) for spec in nodes)
    if any(spec.name == "recorder" for spec in nodes):
        from dicycle_analysis.bags import DICYCLE_TOPICS

        wanted = [
            t.strip()
            for t in doc["recorder"]["ros__parameters"].get("topics", "").split(",")
            if t.strip()
        ]
        count += topic in (wanted or DICYCLE_TOPICS)
    return count


def wait_readers(spec: NodeSpec, nodes, doc) -> str:
    """The node's 'output:readers' list (dicycle_common.output_gate): it opens its inputs (the
    plant: publishes t = 0) only when every reader of its outputs in this run is matched on the
    writer's side, so nothing it publishes is lost to a reader still matching."""
    remap = dict(spec.remaps)
    items = []
    for output in spec.outputs:
        name = output.lstrip("/")
        recorded = "/" + remap.get(name, name)
        if recorded not in publishes(spec, doc):
            continue
        n = readers_of(recorded, nodes, doc)
        if n:
            items.append(f"{output}:{n}")
    return ",".join(items)


def publishes(spec: NodeSpec, doc: dict) -> tuple:
    """The recorded topics this node of the run will publish (an IMU without its encoder
    publishes no wheel_encoder)."""
    if spec.executable == "imu":
        params = {**node_defaults(spec), **doc[spec.name]["ros__parameters"]}
        if not params["publish_encoder"]:
            return tuple(t for t in spec.publishes if not t.endswith("wheel_encoder"))
    return spec.publishes
