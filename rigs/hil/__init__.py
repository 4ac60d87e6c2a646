"""Hardware in the loop: wire format, robot emulator, stub-side link and fault injection."""
