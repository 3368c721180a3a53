"""Servo vendors: one package each (`dynamixel`, `feetech`) on a shared base.

A vendor package holds its control table (`table`), its wire format in both directions
(`frames`: what the host sends and reads back, what the emulator reads and answers) and, in
its `__init__`, the `Vendor` that ties them to its SDK and lists its quirks as data. The bus
(`dyadbot.bus`) and the robot description's servo check (`dyadbot.robot_servo`) reach a
vendor only through `registry.vendor_for(protocol)`. The base modules (`base`,
`control_table`, `framing`) import no vendor; the registry alone imports them all. Nothing
here imports the rest of dyadbot but `dyadbot.errors`.
"""
