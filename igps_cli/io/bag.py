"""A run folder as a rosbag2 bag: ``metadata.yaml`` beside ``log.mcap``.

With it, ``ros2 bag info RUN_DIR`` and ``ros2 bag play RUN_DIR`` (and the ``rosbags`` Python library) take
the folder itself, as they take a folder ``ros2 bag record`` wrote. The file follows rosbag2's metadata
format version 5 (ROS 2 Humble's, which Iron, Jazzy and later still read): storage ``mcap``, one entry per
topic with its type, ``cdr`` serialization and offered QoS, the message counts, the start time and
duration, and the storage file's path relative to the folder.

Written from the finished log's own summary, so the counts are the log's, also for a run that was
interrupted or failed; each topic's QoS is the one its MCAP channel was offered with (as rosbag2 keeps
them equal: readers match the two).
"""

from __future__ import annotations

from pathlib import Path

import yaml

from igps_cli.io.readers import log_contents
from igps_cli.io.run_folder import write_text

METADATA = "metadata.yaml"
#: rosbag2's metadata format of ROS 2 Humble; later distributions read it
VERSION = 5


def bag_metadata(log: Path) -> dict:
    """The rosbag2 metadata of one MCAP log (the ``rosbag2_bagfile_information`` document)."""
    contents = log_contents(log)
    start = contents.start_ns
    duration = contents.end_ns - start
    topics = [
        {
            "topic_metadata": {
                "name": topic,
                "type": msgtype,
                "serialization_format": "cdr",
                "offered_qos_profiles": qos,
            },
            "message_count": count,
        }
        for topic, (msgtype, count, qos) in contents.topics.items()
    ]
    return {
        "rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": contents.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [log.name],
            "files": [
                {
                    "path": log.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": contents.message_count,
                }
            ],
        }
    }


def write_bag_metadata(log: Path) -> Path:
    """Write ``metadata.yaml`` beside ``log`` (atomically) and return its path."""
    path = log.parent / METADATA
    # libyaml's emitter where PyYAML has it (a fifth of the pure-Python one's 10 ms a run): the same
    # document, though it folds the long QoS strings at other places than the Python emitter does.
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    write_text(path, yaml.dump(bag_metadata(log), Dumper=dumper, sort_keys=False))
    return path
