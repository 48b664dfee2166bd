/* The machine's floor for a 1 kHz loop with one UDP round trip per step, all in C.
 *
 * A forked echo process answers each datagram at once (no device model, no Python); the parent
 * paces itself on absolute deadlines (CLOCK_MONOTONIC, clock_nanosleep, then a spin for the last
 * `spin_us`), sends a 64-byte datagram at each step start and blocks in poll() for the answer, as
 * the native ThrustTubeAdapter does. Prints one JSON line: p50/p99/max round trip and start jitter
 * [ms], misses (a step whose work ends after the next deadline), steps.
 *
 *     cc -O2 -o udp_floor benchmarks/udp_floor.c -lm && ./udp_floor [steps] [period_us] [spin_us] [rt_priority]
 *
 * benchmarks/realtime_loop.py compiles and runs it after the emulator's bare loop and the master.
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void sleep_until(double t) {
    struct timespec ts;
    ts.tv_sec = (time_t)t;
    ts.tv_nsec = (long)((t - (double)ts.tv_sec) * 1e9);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0) {}
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double pct(double *v, int n, double p) { return v[(int)(p * (n - 1) + 0.5)]; }

static void realtime(int priority) {
    struct sched_param sp;
    if (priority <= 0) return;
    sp.sched_priority = priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) perror("sched_setscheduler (running without SCHED_FIFO)");
}

int main(int argc, char **argv) {
    int steps = argc > 1 ? atoi(argv[1]) : 20000, k, misses = 0;
    double period = (argc > 2 ? atof(argv[2]) : 1000.0) * 1e-6, spin = (argc > 3 ? atof(argv[3]) : 200.0) * 1e-6;
    int priority = argc > 4 ? atoi(argv[4]) : 0;
    struct sockaddr_in a;
    socklen_t len = sizeof a;
    int server = socket(AF_INET, SOCK_DGRAM, 0), client = socket(AF_INET, SOCK_DGRAM, 0);
    char buf[64] = {0};
    double *rtt = malloc(sizeof(double) * (size_t)steps), *jitter = malloc(sizeof(double) * (size_t)steps), t0;
    pid_t echo;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(server, (struct sockaddr *)&a, sizeof a) != 0 || getsockname(server, (struct sockaddr *)&a, &len) != 0) {
        perror("bind");
        return 1;
    }
    echo = fork();
    if (echo == 0) { /* the echo end: answer every datagram to its sender */
        struct sockaddr_in peer;
        realtime(priority + 1);
        for (;;) {
            socklen_t plen = sizeof peer;
            ssize_t n = recvfrom(server, buf, sizeof buf, 0, (struct sockaddr *)&peer, &plen);
            if (n > 0) sendto(server, buf, (size_t)n, 0, (struct sockaddr *)&peer, plen);
        }
    }
    realtime(priority);
    if (connect(client, (struct sockaddr *)&a, sizeof a) != 0) {
        perror("connect");
        return 1;
    }
    t0 = now_s() + 0.01;
    for (k = 0; k < steps; k++) {
        double due = t0 + k * period, start, end;
        struct pollfd p = {client, POLLIN, 0};
        if (due - now_s() > spin) sleep_until(due - spin);
        while ((start = now_s()) < due) {}
        jitter[k] = start - due;
        send(client, buf, sizeof buf, 0);
        while (poll(&p, 1, 20) == 0) {}
        recv(client, buf, sizeof buf, 0);
        end = now_s();
        rtt[k] = end - start;
        if (end > due + period) misses++;
    }
    kill(echo, SIGKILL);
    waitpid(echo, NULL, 0);
    qsort(rtt, (size_t)steps, sizeof(double), cmp);
    qsort(jitter, (size_t)steps, sizeof(double), cmp);
    printf("{\"c_floor_steps\": %d, \"c_floor_rtt_p50_ms\": %.4f, \"c_floor_rtt_p99_ms\": %.4f, \"c_floor_rtt_max_ms\": %.4f, "
           "\"c_floor_p99_jitter_ms\": %.4f, \"c_floor_max_jitter_ms\": %.4f, \"c_floor_miss_rate\": %.6f}\n",
           steps, 1e3 * pct(rtt, steps, 0.5), 1e3 * pct(rtt, steps, 0.99), 1e3 * rtt[steps - 1],
           1e3 * pct(jitter, steps, 0.99), 1e3 * jitter[steps - 1], (double)misses / steps);
    return 0;
}
