"""Emulators of the cell's real devices, backed by a simulated cell, that the real backends (hal/real) talk to over
their own protocols on loopback sockets (docs/emulator.md).

A device layer: it uses :mod:`hal.sim`, never the tree engine or the leaves.

* :mod:`hal.emulated.realtime`: :class:`~hal.emulated.realtime.RealTimeWorld` steps a
  :class:`~hal.sim.world.SimWorld` paced to the wall clock; its ``lock`` guards pybullet across threads.
* :mod:`hal.emulated.ur_controller`: an emulated UR CB3 controller (RTDE on 30004, the dashboard on 29999, the
  script interfaces on 30001-30003) driving the simulated arm; what ur_rtde 1.6 needs of it (its protocols in
  :mod:`~hal.emulated.ur_rtde_server`, :mod:`~hal.emulated.ur_dashboard`, :mod:`~hal.emulated.ur_script`, the
  sockets in :mod:`~hal.emulated.server`).  ur_rtde holds the GIL while it waits for the controller: serve the
  controller from another process than ur_rtde's clients, as :mod:`hal.emulated.ur_host` does.
* :mod:`hal.emulated.robotiq`: the 2F-140 behind its URCap socket (port 63352), driving the simulated fingers.
* :mod:`hal.emulated.realsense`: the D435 as a librealsense software device fed frames rendered from the cell.
* :mod:`hal.emulated.twin`: the twin cell, the real backends on these emulators of one simulated cell;
  :mod:`hal.emulated.protocol_faults`: the faults a scenario injects at the protocols.
* :mod:`hal.emulated.server`: the emulators' TCP servers (a thread per connection, dropped connections, silence).
"""
