"""The static data flow of blackboard keys: a key is read only after something can have written it, a subtree's input ports included."""

from __future__ import annotations

from bt_grasp.tree.loading.model import Context, Def


def check_data_flow(ctx: Context, root: Def) -> None:
    """Every read of a key has a writer that can run before it, or the key is an initial blackboard value or an input
    port of the top-level file; every input port of an included file has a writer before the include (reported at the
    include, once: the file's own reads of it are not reported again)."""
    written = set(ctx.initial) | ctx.inputs

    def subtree_writes(d: Def) -> set[str]:
        out = set(d.writes)
        for c in d.children:
            out |= subtree_writes(c)
        return out

    def walk(d: Def) -> None:
        if d.kind == "parallel":
            written.update(subtree_writes(d))
        for key, port in d.inputs:
            if key not in written:
                ctx.error(d.mark, d.path, f"subtree '{d.attrs.get('file')}' takes '{key}' (its input port '{port}') but no behaviour that can run "
                                          "before it writes it, and it is not an initial blackboard value")
                written.add(key)
        for key, port, optional in d.reads:
            if key not in written and not optional:
                ctx.error(d.mark, d.path, f"reads '{key}' (port '{port}') but no behaviour that can run before it writes it, and it is not an initial blackboard value")
        written.update(d.writes)
        for c in d.children:
            walk(c)

    walk(root)
