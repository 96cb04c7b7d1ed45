"""The live mill: one ``Simulation`` advanced against the wall clock, steered while it rolls.

Three kinds of thread touch it, and only one touches the simulation:

* the **pacing thread** (``mill``) advances the simulation in blocks of control periods
  (``periods_per_block``), each when its end is due on the wall clock (``lag = wall - simulated`` is
  measured per block, ``pacing``), and applies queued commands (setpoints, controller switches, coil
  changes) between blocks, so the kernel needs no lock;
* the **telemetry thread** (``outbox``) turns each block into per-sample JSON messages for the bus and the
  coil's MCAP archive (``segments``); it is fed through a bounded queue, so a slow bus or disk drops (and
  counts) samples instead of stalling the mill;
* controller synthesis and the trim of a new coil run in a **design process** (``coils.DesignPool``), so
  neither the GIL nor the CPU of the real-time loop is taken by an LMI solve; a coil change waits there
  within a timeout and can be cancelled (``coil_change``), a controller switch likewise (``switches``).

A plant that diverges is restarted from its trim, until its schedule faulted too often (``faults``).

Setpoints arrive by REST or Zenoh and go through the same ``LiveMill.request_setpoint``; a refused one
leaves the mill rolling, changes nothing and is published on ``events`` with its reason. Request threads
read the mill through its last snapshot (``state``).
"""
