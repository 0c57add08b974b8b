"""Training-sample generation: dataset spec, coordinator, one-shard tasks, local multi-process runs.

``spec.DatasetSpec`` -> ``coordinator.create_store(spec, url)`` -> ``shard.generate_shard(url, i)`` for every
shard (any order, any number of processes or Celery workers) -> ``writer.finalize``.
``local.generate_local(spec, url, workers)`` does all of it on this machine.
"""
