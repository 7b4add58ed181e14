/* runlock.h - one writer per run directory. A process that writes a run (clnerf train,
 * fresh, --resume or --init-weights --iters 0; under mpirun rank 0) holds an exclusive
 * flock(2) on RUN/.lock for as long as it writes; the file records who holds it:
 *
 *   pid 12345
 *   host NAME
 *   started 2026-12-25 13:40:02 UTC
 *   command clnerf train --out RUN --resume
 *
 * A second writer is refused at once, before it writes anything, with one line naming
 * the directory and the holder. The kernel drops the lock when its holder dies (kill -9,
 * a crash), so a stale file never blocks a restart, and its content is not trusted: it
 * is believed only when its pid is alive (else the holder is looked up in /proc/locks).
 * Readers (render, eval, view) never take the lock: checkpoints switch atomically
 * (checkpoint.h), so they read a complete one while a run trains. */
#ifndef CLNERF_RUNLOCK_H
#define CLNERF_RUNLOCK_H

#define RUNLOCK_FILE ".lock"

/* Takes dir's lock, creating dir when absent. Taking a lock this process already holds
 * counts once more (release it as often). Returns 0; CN_EINPUT (exit 2) with a one-line
 * error "DIR: ... pid P on HOST, started T (COMMAND) ..." when another process holds it;
 * CN_ERUNTIME when dir cannot be created. On a file system without locks (ENOLCK) it
 * notes that on stderr and returns 0: one writer is then not enforced. */
int runlock_take(const char *dir);
/* Undoes one runlock_take of dir. The last one removes RUN/.lock and unlocks, then
 * removes the directories runlock_take created (dir and missing parents) that nothing
 * else was written into (a run refused for bad input leaves no empty directory behind). */
void runlock_release(const char *dir);

/* The same for a job (mpirun -n K: rank 0 owns the run directory): rank 0 takes or
 * releases the lock, and every rank learns whether rank 0 could (0, or the exit code,
 * reported by rank 0 alone). Without MPI, runlock_take and runlock_release. */
int runlock_take_job(const char *dir);
void runlock_release_job(const char *dir);

#endif
