"""A master's schedule: the ordered operations of one communication step (``(GET, exchange)``,
``(SET, exchange)``, ``(STEP, component)``), checked, and what it lets a loop leave out: a get whose
values were just recorded, a recorded value a get of the step already holds. Both loops (the
Python one of :mod:`.master` and the compiled one of :mod:`.compiled`) run the same list."""
from __future__ import annotations

from ..errors import SystemDefinitionError

#: the operations of a schedule: an exchange's get, an exchange's set, a component's doStep
GET, SET, STEP = "get", "set", "step"


def check_schedule(operations, order, exchanges, name):
    """Refuse a schedule that does not get and then set each exchange once and step each component
    once (``name``: the algorithm's, for the message)."""
    where = f"the {name} schedule"
    gets, sets, steps = [], [], []
    for code, operand in operations:
        {GET: gets, SET: sets, STEP: steps}[code].append(operand)
    if sorted(steps) != sorted(order):
        raise SystemDefinitionError(f"{where} steps {steps}, not each of {list(order)} once")
    for e in exchanges:
        if [x is e for x in gets].count(True) != 1 or [x is e for x in sets].count(True) != 1:
            raise SystemDefinitionError(f"{where} does not get and set {e.src_name} -> {e.dst_name} once")
    if len(gets) != len(exchanges) or len(sets) != len(exchanges):
        raise SystemDefinitionError(f"{where} has operations on exchanges not of this system")
    for e in exchanges:
        first = next(code for code, x in operations if x is e)
        if first != GET:
            raise SystemDefinitionError(f"{where} sets {e.src_name} -> {e.dst_name} before getting it")


def share_values(operations, samplers):
    """No FMI call that is not needed, as the schedule allows:

    * an exchange whose values were all recorded at t_k, from a source neither set nor stepped
      before its get in the step, takes them from the recorded row (``Exchange.reuse``);
    * a recording at t_k+1 takes the values an exchange got from a component after the
      component's step when nothing sets or steps it after that get (``Sampler.copy``).
    """
    recorded = {(s.name, s.get_name, vr): column for s in samplers for column, vr in zip(s.columns, s.vr)}

    def touches(code, operand):  # the component whose outputs the operation may change
        return operand.dst_name if code == SET else operand if code == STEP else None
    touched = set()
    for code, operand in operations:
        if code == GET:
            columns = [recorded.get((operand.src_name, operand.get_name, vr)) for vr in operand.src_vr]
            if operand.src_name not in touched and None not in columns:
                operand.reuse = columns
        touched.add(touches(code, operand))
    touched_after, later = [set() for _ in operations], set()
    for p in range(len(operations) - 1, -1, -1):
        touched_after[p] = set(later)
        later.add(touches(*operations[p]))
    got, stepped = {}, set()
    for p, (code, operand) in enumerate(operations):
        if code == STEP:
            stepped.add(operand)
        elif (code == GET and operand.reuse is None and operand.src_name in stepped
              and operand.src_name not in touched_after[p]):
            for j, vr in enumerate(operand.src_vr):
                got[(operand.src_name, operand.get_name, vr)] = (operand, j)
    for s in samplers:
        sources = [got.get((s.name, s.get_name, vr)) for vr in s.vr]
        if None not in sources:
            s.copy = sources
