/* A bare fixed-rate loop that does nothing but wake at its deadlines: what the machine alone
 * allows a periodic task. Same policy as hil's real-time loop (absolute deadlines on
 * CLOCK_MONOTONIC, an overrun skips the deadlines already passed), pinned to one CPU, SCHED_FIFO,
 * memory locked. Run beside the gateway by bench_loop.py.
 *
 *   clock_probe PERIOD_S DURATION_S CPU PRIORITY THRESHOLD_S
 *
 * Prints "stall CPU DEADLINE_EPOCH_NS LATENESS_NS" for every wake-up later than THRESHOLD_S, then
 * "summary CPU TICKS OVERRUNS MAX_LATENESS_NS" at the end of the duration or on SIGTERM. */
#define _GNU_SOURCE
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>

static volatile sig_atomic_t stopping = 0;

static void on_term(int signum) { (void)signum; stopping = 1; }

static long long ns_of(struct timespec t) { return t.tv_sec * 1000000000LL + t.tv_nsec; }

static struct timespec timespec_of(long long ns) {
    struct timespec t = {ns / 1000000000LL, ns % 1000000000LL};
    return t;
}

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: clock_probe PERIOD_S DURATION_S CPU PRIORITY THRESHOLD_S\n");
        return 2;
    }
    long long period = (long long)(atof(argv[1]) * 1e9), duration = (long long)(atof(argv[2]) * 1e9);
    int cpu = atoi(argv[3]), priority = atoi(argv[4]);
    long long threshold = (long long)(atof(argv[5]) * 1e9);
    setvbuf(stdout, NULL, _IOLBF, 0);
    signal(SIGTERM, on_term);
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) perror("sched_setaffinity");
    struct sched_param param = {.sched_priority = priority};
    if (priority > 0 && sched_setscheduler(0, SCHED_FIFO, &param) != 0) perror("SCHED_FIFO");
    mlockall(MCL_CURRENT | MCL_FUTURE);
    struct timespec now, real;
    clock_gettime(CLOCK_MONOTONIC, &now);
    clock_gettime(CLOCK_REALTIME, &real);
    long long epoch_offset = ns_of(real) - ns_of(now);
    long long start = ns_of(now) + period, end = start + duration, max_late = 0, ticks = 0, overruns = 0;
    for (long long k = 0;; ticks++) {
        long long deadline = start + k * period;
        if (deadline >= end || stopping) break;
        struct timespec wake = timespec_of(deadline);
        if (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, NULL) != 0) break;  /* SIGTERM */
        clock_gettime(CLOCK_MONOTONIC, &now);
        long long late = ns_of(now) - deadline;
        if (late > max_late) max_late = late;
        if (late > threshold) printf("stall %d %lld %lld\n", cpu, deadline + epoch_offset, late);
        k++;
        if (ns_of(now) > start + k * period) {
            overruns++;
            k = (ns_of(now) - start) / period + 1;
        }
    }
    printf("summary %d %lld %lld %lld\n", cpu, ticks, overruns, max_late);
    return 0;
}
