"""
Recording runs to MCAP files in the form rosbag2's MCAP storage writes (ROS 2 Jazzy).

:mod:`.schemas` builds what rosbag2 stores beside the messages (the ``ros2msg`` schema text of
a message type, the ``offered_qos_profiles`` YAML, the type hash) from the installed interface
files; :mod:`.recorder` writes the file through a writer process (:mod:`._writer`, fed
and watched by :mod:`.writer_link`). None imports rclpy: tests and tools record without a
node, and the ``sim`` node hands the recorder the CDR bytes it publishes.
:mod:`.reader` reads a recording back (finalised, or cut short by a crash) for ``replay``
and ``analyze``.
"""
