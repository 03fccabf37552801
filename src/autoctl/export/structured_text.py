"""IEC 61131-3 Structured Text export: one ``FUNCTION_BLOCK`` translated from the law's instructions.

The C export and this one come from the same description: the SX instruction list of the law's
CasADi functions (:mod:`autoctl.export.law`), which CasADi's C code generator also walks. Each
instruction becomes one ST assignment to a work variable, in the same order, with the same
operands and the same constants (printed with round-trip precision), so a PLC executes the same
IEEE double arithmetic as the compiled C step (``LREAL`` is the IEC 64-bit float).

The function block (``FB_<name>``):

* inputs: every measured CV (``<cv>``), its set-point (``<cv>_sp``), every measured disturbance,
  and ``Reset`` (TRUE restarts the law on this call); physical units, ``LREAL``;
* outputs: every MV (``<mv>``, within its actuator limits), its unsaturated command (``<mv>_cmd``)
  and ``Error`` (TRUE when an input was NaN or infinite: outputs and state are then held);
* retained state: the controller state ``ac_c<i>`` (integrators, then PID filters), the call
  counter ``ac_k`` and ``ac_started``.

Sampling-time contract: call the block exactly once per cycle of a cyclic task whose interval is
``AC_DT`` (the design's control interval, in the model's time unit; the integrators and the
derivative filter assume it, and the time a feedforward rule sees is ``ac_k * AC_DT``). The first
call after ``Reset`` (or power-up) starts the PID filters from that call's measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import casadi as ca

from ..errors import ExportError
from .c_code import comment_text
from .law import ControllerLaw, c_identifier

__all__ = ["STExport", "function_block", "plcopen_xml", "write_st"]

#: ST keywords and standard names a signal identifier must not take (compared case-insensitively).
_RESERVED = {
    "ABS", "ACTION", "AND", "ANY", "ARRAY", "AT", "BOOL", "BY", "BYTE", "CASE", "CONFIGURATION", "CONSTANT", "DATE",
    "DINT", "DO", "DT", "DWORD", "ELSE", "ELSIF", "END_CASE", "END_FOR", "END_IF", "END_REPEAT", "END_VAR",
    "END_WHILE", "EXIT", "EXP", "EXPT", "FALSE", "FOR", "FUNCTION", "FUNCTION_BLOCK", "IF", "INT", "LINT", "LN", "LOG",
    "LREAL", "MAX", "MIN", "MOD", "NOT", "OF", "OR", "PROGRAM", "REAL", "REPEAT", "RETAIN", "RETURN", "SEL", "SINT",
    "SQRT", "STRING", "STRUCT", "THEN", "TIME", "TO", "TOD", "TRUE", "TYPE", "UDINT", "UINT", "ULINT", "UNTIL", "USINT",
    "VAR", "VAR_INPUT", "VAR_OUTPUT", "VAR_IN_OUT", "VAR_TEMP", "WHILE", "WORD", "XOR", "ERROR", "RESET",
}

_BINARY = {ca.OP_ADD: "{a} + {b}", ca.OP_SUB: "{a} - {b}", ca.OP_MUL: "{a} * {b}", ca.OP_DIV: "{a} / {b}",
           ca.OP_FMIN: "MIN({a}, {b})", ca.OP_FMAX: "MAX({a}, {b})", ca.OP_POW: "EXPT({a}, {b})",
           ca.OP_CONSTPOW: "EXPT({a}, {b})",
           ca.OP_LT: "BOOL_TO_LREAL({a} < {b})", ca.OP_LE: "BOOL_TO_LREAL({a} <= {b})",
           ca.OP_EQ: "BOOL_TO_LREAL({a} = {b})", ca.OP_NE: "BOOL_TO_LREAL({a} <> {b})",
           ca.OP_AND: "BOOL_TO_LREAL(({a} <> 0.0) AND ({b} <> 0.0))",
           ca.OP_OR: "BOOL_TO_LREAL(({a} <> 0.0) OR ({b} <> 0.0))"}
_UNARY = {ca.OP_ASSIGN: "{a}", ca.OP_NEG: "-{a}", ca.OP_TWICE: "2.0 * {a}", ca.OP_SQ: "{a} * {a}",
          ca.OP_INV: "1.0 / {a}", ca.OP_EXP: "EXP({a})", ca.OP_LOG: "LN({a})", ca.OP_SQRT: "SQRT({a})",
          ca.OP_FABS: "ABS({a})", ca.OP_SIN: "SIN({a})", ca.OP_COS: "COS({a})", ca.OP_TAN: "TAN({a})",
          ca.OP_NOT: "BOOL_TO_LREAL({a} = 0.0)"}
_OP_NAMES = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


@dataclass(frozen=True)
class STExport:
    """The files of a Structured Text export."""

    name: str
    structured_text: Path
    plcopen_xml: Path


def st_real(value: float) -> str:
    """An ``LREAL`` literal that reads back as exactly ``value`` (IEC needs a decimal point)."""
    if not math.isfinite(value):
        raise ExportError("law", f"holds the constant {value!r}, which Structured Text cannot write.",
                          "check the feedforward rules and the actuator bounds for infinite values.")
    text = repr(float(value)).upper()
    mantissa, _, exponent = text.partition("E")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (f"E{exponent}" if exponent else "")


@dataclass(frozen=True)
class _Names:
    """ST identifiers of the block's signals (sanitized plant names, checked for clashes)."""

    y: list[str]
    r: list[str]
    d: list[str]
    u: list[str]
    u_cmd: list[str]
    states: list[str]
    next_states: list[str]


def _signal_names(law: ControllerLaw) -> _Names:
    def ident(name: str, field: str) -> str:
        text = c_identifier(name, what=field)
        return f"{text}_sig" if text.upper() in _RESERVED or text.lower().startswith("ac_") else text

    names = _Names(
        y=[ident(p.name, f"plant.cvs[{p.name!r}]") for p in law.measurements],
        r=[ident(p.name, f"plant.cvs[{p.name!r}]") for p in law.setpoints],
        d=[ident(p.name, f"plant.disturbances[{p.name!r}]") for p in law.disturbances],
        u=[ident(p.name, f"plant.mvs[{p.name!r}]") for p in law.mvs],
        u_cmd=[ident(f"{p.name}_cmd", f"plant.mvs[{p.name!r}]") for p in law.mvs],
        states=[f"ac_c{i}" for i in range(law.n_states)], next_states=[f"ac_cn{i}" for i in range(law.n_states)])
    every = names.y + names.r + names.d + names.u + names.u_cmd
    seen: dict[str, str] = {}
    for text in every:
        key = text.upper()
        if key in seen:
            raise ExportError("plant channels", f"two signals become the same ST identifier {text!r} "
                              "(IEC 61131-3 names are case-insensitive; other characters become '_').",
                              "rename one of the channels in the model so their names differ in letters or digits.")
        seen[key] = text
    return names


def _translate(fn: ca.Function, inputs: list[list[str]], outputs: list[list[str]]) -> tuple[list[str], int]:
    """ST statements for the instructions of ``fn`` (work variables ``ac_w<i>``) and the work count.

    Loads of an input or a constant are not statements of their own: the operand is written where
    the work variable it loaded is next read (an exact substitution, so the arithmetic, its order
    and its constants are the C step's; the block is only shorter).
    """
    lines, n_work = [], 0
    operand: dict[int, str] = {}  # work variable -> the input or literal it holds right now

    def read(i: int) -> str:
        return operand.get(i) or f"ac_w{i}"

    def write(i: int) -> str:
        nonlocal n_work
        n_work = max(n_work, i + 1)
        operand.pop(i, None)
        return f"ac_w{i}"

    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            operand[outs[0]] = inputs[ins[0]][ins[1]]
        elif op == ca.OP_CONST:
            literal = st_real(fn.instruction_constant(k))
            operand[outs[0]] = f"({literal})" if literal.startswith("-") else literal
        elif op == ca.OP_OUTPUT:
            lines.append(f"{outputs[outs[0]][outs[1]]} := {read(ins[0])};")
        elif op == ca.OP_IF_ELSE_ZERO:
            cond, value = read(ins[0]), read(ins[1])
            target = write(outs[0])
            lines.append(f"IF {cond} <> 0.0 THEN {target} := {value}; ELSE {target} := 0.0; END_IF;")
        elif op in _BINARY:
            a, b = read(ins[0]), read(ins[1])
            lines.append(f"{write(outs[0])} := {_BINARY[op].format(a=a, b=b)};")
        elif op in _UNARY:
            a = read(ins[0])
            lines.append(f"{write(outs[0])} := {_UNARY[op].format(a=a)};")
        else:
            raise ExportError("law", f"uses the operation {_OP_NAMES.get(op, op)}, which has no Structured Text form here.",
                              "export to C instead, or keep feedforward rules to + - * / min max exp log sqrt abs.")
    return lines, n_work


def function_block(law: ControllerLaw, name: str | None = None) -> tuple[str, str, dict]:
    """``(full ST source, body statements, interface)`` of the law's function block."""
    if name is not None and name != law.identifier:
        law = law.renamed(name)
    n = _signal_names(law)
    step_lines, n_step = _translate(law.step, [n.states, n.y, n.r, n.d, ["ac_t"]], [n.u, n.next_states, n.u_cmd])
    start_lines, n_start = _translate(law.start, [n.y, n.r], [n.states])
    checked = n.y + n.r + n.d
    finite = " OR ".join(f"NOT ({v} = {v}) OR ABS({v}) > 1.7976931348623157E308" for v in checked) or "FALSE"
    body = [
        "Error := FALSE;",
        "IF Reset THEN",
        *[f"    {s} := 0.0;" for s in n.states],
        "    ac_k := 0;",
        "    ac_started := FALSE;",
        "END_IF;",
        "(* A NaN or infinite input would enter the integrators: hold outputs and state instead. *)",
        f"IF {finite} THEN",
        "    Error := TRUE;",
        "    RETURN;",
        "END_IF;",
        "IF NOT ac_started THEN",
        *[f"    {line}" for line in start_lines],
        "    ac_started := TRUE;",
        "END_IF;",
        "ac_t := LINT_TO_LREAL(ac_k) * AC_DT;",
        *step_lines,
        *[f"{s} := {sn};" for s, sn in zip(n.states, n.next_states)],
        "ac_k := ac_k + 1;",
    ]
    body_text = "\n".join(body) + "\n"
    units = {p_name: comment_text(p.unit) for p_name, p in zip(n.y + n.r + n.d + n.u,
                                                                law.measurements + law.setpoints + law.disturbances + law.mvs)}
    interface = {
        "inputs": [(v, "LREAL", f"{units[v]}") for v in n.y + n.r + n.d] + [("Reset", "BOOL", "restart the law")],
        "outputs": [(v, "LREAL", units[v]) for v in n.u] + [(c, "LREAL", f"{units[u]}, unsaturated")
                                                            for c, u in zip(n.u_cmd, n.u)]
                   + [("Error", "BOOL", "an input was not finite")],
        "retained": [(s, "LREAL", label) for s, label in zip(n.states, law.state_names)]
                    + [("ac_k", "LINT", "calls since start"), ("ac_started", "BOOL", "")],
        "locals": [("ac_t", "LREAL", "time since start")] + [(s, "LREAL", "") for s in n.next_states]
                  + [(f"ac_w{i}", "LREAL", "") for i in range(max(n_step, n_start))],
        "constants": [("AC_DT", "LREAL", st_real(law.dt_control_s))],
        "name": f"FB_{law.identifier}",
    }
    loops = "; ".join(f"{comment_text(lp.cv)} <- {comment_text(lp.mv)} ({'PID' if i in law.spec.pid_loops else 'PI'})"
                      for i, lp in enumerate(law.spec.loops))
    header = (f"(* {interface['name']}: the controller autoctl tuned for plant '{comment_text(law.name)}'. Generated; "
              f"do not edit.\n   Loops: {loops}. Anti-windup: {law.spec.anti_windup.kind}.\n"
              f"   Sampling contract: call exactly once per cycle of a cyclic task with interval AC_DT = "
              f"{law.dt_control_s!r} {comment_text(law.time_unit)}.\n   Signals in physical units. *)\n")

    def section(keyword: str, rows, init: bool = False) -> list[str]:
        out = [keyword]
        for var, typ, note in rows:
            value = f" := {note}" if init else ""
            comment = f" (* {note} *)" if note and not init else ""
            out.append(f"    {var} : {typ}{value};{comment}")
        return out + ["END_VAR"]

    declarations = [
        *section("VAR_INPUT", interface["inputs"]), *section("VAR_OUTPUT", interface["outputs"]),
        *section("VAR RETAIN", interface["retained"]), *section("VAR", interface["locals"]),
        *section("VAR CONSTANT", interface["constants"], init=True),
    ]
    source = header + f"FUNCTION_BLOCK {interface['name']}\n" + "\n".join(declarations) + "\n" + body_text \
        + "END_FUNCTION_BLOCK\n"
    return source, body_text, interface


_TC6 = "http://www.plcopen.org/xml/tc6_0201"
_XHTML = "http://www.w3.org/1999/xhtml"


def plcopen_xml(body: str, interface: dict) -> str:
    """The function block as a PLCopen TC6 XML (v2.01) project with one POU."""
    ET.register_namespace("", _TC6)
    ET.register_namespace("xhtml", _XHTML)
    q = lambda tag: f"{{{_TC6}}}{tag}"  # noqa: E731 - a qualified-name shorthand
    project = ET.Element(q("project"))
    ET.SubElement(project, q("fileHeader"), companyName="autoctl", productName="autoctl", productVersion="1",
                  creationDateTime="1970-01-01T00:00:00")
    content = ET.SubElement(project, q("contentHeader"), name=interface["name"])
    coord = ET.SubElement(content, q("coordinateInfo"))
    for part in ("fbd", "ld", "sfc"):
        ET.SubElement(ET.SubElement(coord, q(part)), q("scaling"), x="1", y="1")
    types = ET.SubElement(project, q("types"))
    ET.SubElement(types, q("dataTypes"))
    pous = ET.SubElement(types, q("pous"))
    pou = ET.SubElement(pous, q("pou"), name=interface["name"], pouType="functionBlock")
    iface = ET.SubElement(pou, q("interface"))

    def variables(tag: str, rows, attrs=None, init: bool = False):
        group = ET.SubElement(iface, q(tag), **(attrs or {}))
        for var, typ, note in rows:
            v = ET.SubElement(group, q("variable"), name=var)
            ET.SubElement(ET.SubElement(v, q("type")), q(typ))
            if init:
                ET.SubElement(ET.SubElement(v, q("initialValue")), q("simpleValue"), value=note)
            elif note:
                ET.SubElement(ET.SubElement(v, q("documentation")), f"{{{_XHTML}}}p").text = note

    variables("inputVars", interface["inputs"])
    variables("outputVars", interface["outputs"])
    variables("localVars", interface["retained"], {"retain": "true"})
    variables("localVars", interface["locals"])
    variables("localVars", interface["constants"], {"constant": "true"}, init=True)
    st = ET.SubElement(ET.SubElement(pou, q("body")), q("ST"))
    ET.SubElement(st, f"{{{_XHTML}}}p").text = body
    ET.SubElement(ET.SubElement(project, q("instances")), q("configurations"))
    ET.indent(project)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(project, encoding="unicode") + "\n"


def write_st(law: ControllerLaw, out_dir: str | Path, *, name: str | None = None) -> STExport:
    """Write ``FB_<name>.st`` and ``FB_<name>.xml`` (PLCopen) into ``out_dir`` (created)."""
    source, body, interface = function_block(law, name)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError("out", f"cannot create {out} ({exc.strerror}).", "pass a writable folder.") from None
    st_path, xml_path = out / f"{interface['name']}.st", out / f"{interface['name']}.xml"
    st_path.write_text(source, encoding="utf-8")
    xml_path.write_text(plcopen_xml(body, interface), encoding="utf-8")
    return STExport(name=interface["name"], structured_text=st_path, plcopen_xml=xml_path)
