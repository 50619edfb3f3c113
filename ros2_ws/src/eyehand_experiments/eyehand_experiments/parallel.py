"""The experiment commands' worker processes: how many, and the World each keeps."""


def resolve_jobs(jobs):
    """The number of worker processes: ``jobs``, or every core when None (joblib's count)."""
    import joblib
    jobs = joblib.cpu_count() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f'jobs must be >= 1, got {jobs}')
    return jobs


_WORKER_WORLDS = {}


def worker_world(robot, image_size):
    """This process's World of ``robot`` (one kept per worker process, rebuilt for another robot)."""
    key = (robot.name, tuple(image_size))
    if key not in _WORKER_WORLDS:
        for old in _WORKER_WORLDS.values():
            old.close()
        _WORKER_WORLDS.clear()
        from eyehand_sim.world import World
        _WORKER_WORLDS[key] = World(gui=False, seed=0, num_objects=0, image_size=tuple(image_size), robot=robot)
    return _WORKER_WORLDS[key]
