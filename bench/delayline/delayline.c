/*
 * delayline: a delaying Ethernet switch between network namespaces.
 *
 * It opens one TAP device in each named network namespace (the TAP is made inside
 * the namespace, so it never exists outside it, and it vanishes when this process
 * exits), and forwards every Ethernet frame read from one port to the port its
 * destination MAC was learnt on (broadcast, multicast and unknown destinations go to
 * every other port). Each copy leaves after its own one-way delay:
 *
 *     delay = D                      (--jitter-us 0: frames keep their order)
 *     delay = D + J * (2u - 1)       (--jitter uniform: U[D - J, D + J])
 *     delay = max(0, D + J * z)      (--jitter normal: z ~ N(0, 1), J the deviation)
 *
 * and is dropped with probability P (--loss). Every draw is keyed by (seed, purpose,
 * input port, output port, the copy's number on that port pair): no shared stream, so
 * the k-th frame from port a to port b meets the same fate in every run with the same
 * seed. --keep-order makes a jittered copy leave no earlier than the copy before it on
 * the same port pair (a link that delays but does not reorder).
 *
 * Accuracy: every copy has its own due time in a heap; the loop sleeps in ppoll() with
 * a nanosecond timeout until the earliest one. With SCHED_FIFO and a timer slack of
 * 1 ns the wake-up is a few microseconds late even on a loaded machine; without them
 * it can be late by milliseconds. Memory is locked (mlockall) so that no page fault
 * delays a frame.
 *
 * Output: "ready" on stdout once every port is open; on SIGUSR1 and at exit one JSON
 * line of counters and of how late frames left (the switch's own error), and SIGUSR1
 * resets them. SIGTERM, SIGINT and SIGHUP end it; so does its parent's death.
 * Every buffer is bounded: a frame that finds the queue full is dropped and counted.
 *
 * Usage: delayline [options] NETNS:IFNAME [NETNS:IFNAME ...]   (see usage() below)
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <linux/if.h>
#include <linux/if_tun.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#define MAX_PORTS 16
#define FRAME_MAX 2048          /* an MTU of 1500 gives frames of at most 1514 bytes */
#define READ_BURST 64           /* frames read from one port before looking at the clock */
#define MAC_SLOTS 1024          /* learnt addresses (direct-mapped: a clash forgets one) */
#define LATE_BUCKETS 20000      /* lateness histogram: 1 us buckets up to 20 ms */

struct slot {
    uint64_t due;               /* CLOCK_MONOTONIC ns */
    uint64_t seq;               /* ties broken by arrival: FIFO at equal due times */
    uint16_t len;
    uint8_t out;
    uint8_t data[FRAME_MAX];
};

struct port {
    char ns[64];
    char ifname[IFNAMSIZ];
    int fd;
    uint64_t rx, tx, tx_err, bytes_rx;
};

struct mac_entry {
    uint8_t mac[6];
    uint8_t port;
    uint8_t used;
};

static struct port ports[MAX_PORTS];
static int nports;
static struct slot *pool;
static uint32_t *heap;          /* slot indices, a min-heap on (due, seq) */
static uint32_t *free_list;
static uint32_t heap_n, free_n, qcap;
static struct mac_entry macs[MAC_SLOTS];
static uint64_t pair_count[MAX_PORTS][MAX_PORTS];
static uint64_t pair_last_due[MAX_PORTS][MAX_PORTS];
static uint64_t seq_next;

static uint64_t opt_delay_ns, opt_jitter_ns, opt_seed;
static double opt_loss;
static int opt_normal, opt_keep_order, opt_prio = 50, opt_require_rt;

/* counters since the last report */
static uint64_t c_in, c_out, c_lost, c_full, c_oversize, c_copies;
static uint64_t late_hist[LATE_BUCKETS + 1];
static uint64_t late_max_ns, late_n;
static double late_sum_ns;
static int rt_ok;

static volatile sig_atomic_t stop_flag, report_flag;

static void on_signal(int sig) {
    if (sig == SIGUSR1)
        report_flag = 1;
    else
        stop_flag = 1;
}

static void die(const char *what) {
    fprintf(stderr, "delayline: %s: %s\n", what, strerror(errno));
    exit(1);
}

static uint64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

/* ------------------------------------------------------------ keyed draws */
static uint64_t mix64(uint64_t z) {          /* splitmix64's finaliser */
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

/* a uniform in [0, 1) keyed by (seed, purpose, in port, out port, copy number) */
static double keyed_uniform(uint64_t purpose, int in, int out, uint64_t n) {
    uint64_t h = mix64(opt_seed);
    h = mix64(h ^ purpose);
    h = mix64(h ^ ((uint64_t)in << 8 | (uint64_t)out));
    h = mix64(h ^ n);
    return (double)(h >> 11) * 0x1.0p-53;
}

enum { P_LOSS = 1, P_JITTER = 2, P_NORMAL2 = 3 };

static uint64_t draw_delay(int in, int out, uint64_t n) {
    if (opt_jitter_ns == 0)
        return opt_delay_ns;
    double d;
    if (opt_normal) {
        double u1 = keyed_uniform(P_JITTER, in, out, n), u2 = keyed_uniform(P_NORMAL2, in, out, n);
        double z = sqrt(-2.0 * log(1.0 - u1)) * cos(2.0 * M_PI * u2);
        d = (double)opt_delay_ns + (double)opt_jitter_ns * z;
    } else {
        double u = keyed_uniform(P_JITTER, in, out, n);
        d = (double)opt_delay_ns + (double)opt_jitter_ns * (2.0 * u - 1.0);
    }
    return d > 0 ? (uint64_t)d : 0;
}

/* ------------------------------------------------------------ the heap */
static int earlier(uint32_t a, uint32_t b) {
    return pool[a].due < pool[b].due || (pool[a].due == pool[b].due && pool[a].seq < pool[b].seq);
}

static void heap_push(uint32_t s) {
    uint32_t i = heap_n++;
    heap[i] = s;
    while (i > 0) {
        uint32_t p = (i - 1) / 2;
        if (!earlier(heap[i], heap[p]))
            break;
        uint32_t t = heap[i]; heap[i] = heap[p]; heap[p] = t;
        i = p;
    }
}

static uint32_t heap_pop(void) {
    uint32_t top = heap[0];
    heap[0] = heap[--heap_n];
    uint32_t i = 0;
    for (;;) {
        uint32_t l = 2 * i + 1, r = l + 1, m = i;
        if (l < heap_n && earlier(heap[l], heap[m])) m = l;
        if (r < heap_n && earlier(heap[r], heap[m])) m = r;
        if (m == i)
            break;
        uint32_t t = heap[i]; heap[i] = heap[m]; heap[m] = t;
        i = m;
    }
    return top;
}

/* ------------------------------------------------------------ the switch */
static unsigned mac_hash(const uint8_t *m) {
    uint64_t v = 0;
    memcpy(&v, m, 6);
    return (unsigned)(mix64(v) % MAC_SLOTS);
}

static void learn(const uint8_t *src, int port) {
    if (src[0] & 1)
        return;                 /* a multicast source is bogus: learn nothing from it */
    struct mac_entry *e = &macs[mac_hash(src)];
    memcpy(e->mac, src, 6);
    e->port = (uint8_t)port;
    e->used = 1;
}

static int lookup(const uint8_t *dst) {
    if (dst[0] & 1)
        return -1;              /* broadcast or multicast: flood */
    struct mac_entry *e = &macs[mac_hash(dst)];
    return e->used && memcmp(e->mac, dst, 6) == 0 ? e->port : -1;
}

static void enqueue(const uint8_t *frame, size_t len, int in, int out, uint64_t t_in) {
    uint64_t n = pair_count[in][out]++;
    c_copies++;
    if (opt_loss > 0 && keyed_uniform(P_LOSS, in, out, n) < opt_loss) {
        c_lost++;
        return;
    }
    if (free_n == 0) {
        c_full++;
        return;
    }
    uint32_t s = free_list[--free_n];
    uint64_t due = t_in + draw_delay(in, out, n);
    if (opt_keep_order && due < pair_last_due[in][out])
        due = pair_last_due[in][out];
    pair_last_due[in][out] = due;
    pool[s].due = due;
    pool[s].seq = seq_next++;
    pool[s].len = (uint16_t)len;
    pool[s].out = (uint8_t)out;
    memcpy(pool[s].data, frame, len);
    heap_push(s);
}

static void read_port(int in) {
    static uint8_t buf[65536];
    for (int k = 0; k < READ_BURST; k++) {
        ssize_t len = read(ports[in].fd, buf, sizeof buf);
        if (len < 0) {
            if (errno != EAGAIN && errno != EINTR)
                ports[in].tx_err++;     /* counted; the port stays open */
            return;
        }
        uint64_t t_in = now_ns();
        c_in++;
        ports[in].rx++;
        ports[in].bytes_rx += (uint64_t)len;
        if (len < 14) {
            c_oversize++;               /* not an Ethernet frame */
            continue;
        }
        if (len > FRAME_MAX) {
            c_oversize++;
            continue;
        }
        learn(buf + 6, in);
        int out = lookup(buf);
        if (out == in)
            continue;                   /* for a host on the same port: not ours to send */
        if (out >= 0) {
            enqueue(buf, (size_t)len, in, out, t_in);
        } else {
            for (int p = 0; p < nports; p++)
                if (p != in)
                    enqueue(buf, (size_t)len, in, p, t_in);
        }
    }
}

static void send_due(void) {
    while (heap_n > 0) {
        uint64_t t = now_ns();
        uint32_t s = heap[0];
        if (pool[s].due > t)
            return;
        heap_pop();
        struct port *p = &ports[pool[s].out];
        if (write(p->fd, pool[s].data, pool[s].len) < 0)
            p->tx_err++;
        else
            p->tx++;
        c_out++;
        uint64_t late = t - pool[s].due;
        late_hist[late / 1000 < LATE_BUCKETS ? late / 1000 : LATE_BUCKETS]++;
        late_sum_ns += (double)late;
        late_n++;
        if (late > late_max_ns)
            late_max_ns = late;
        free_list[free_n++] = s;
    }
}

static double late_quantile_us(double q) {
    if (late_n == 0)
        return 0;
    uint64_t want = (uint64_t)ceil(q * (double)late_n), acc = 0;
    if (want == 0)
        want = 1;
    for (int b = 0; b <= LATE_BUCKETS; b++) {
        acc += late_hist[b];
        if (acc >= want)
            return (double)b + 0.5;
    }
    return (double)LATE_BUCKETS;
}

static void report(void) {
    printf("{\"frames_in\": %llu, \"copies\": %llu, \"frames_out\": %llu, \"lost\": %llu, "
           "\"queue_full\": %llu, \"bad_size\": %llu, \"queued\": %u, \"realtime\": %s, "
           "\"late_us_p50\": %.1f, \"late_us_p99\": %.1f, \"late_us_mean\": %.1f, "
           "\"late_us_max\": %.1f, \"ports\": [",
           (unsigned long long)c_in, (unsigned long long)c_copies, (unsigned long long)c_out,
           (unsigned long long)c_lost, (unsigned long long)c_full,
           (unsigned long long)c_oversize, heap_n, rt_ok ? "true" : "false",
           late_quantile_us(0.5), late_quantile_us(0.99),
           late_n ? late_sum_ns / (double)late_n / 1e3 : 0.0, (double)late_max_ns / 1e3);
    for (int p = 0; p < nports; p++)
        printf("%s{\"netns\": \"%s\", \"rx\": %llu, \"tx\": %llu, \"errors\": %llu}",
               p ? ", " : "", ports[p].ns, (unsigned long long)ports[p].rx,
               (unsigned long long)ports[p].tx, (unsigned long long)ports[p].tx_err);
    printf("]}\n");
    fflush(stdout);
    c_in = c_out = c_lost = c_full = c_oversize = c_copies = 0;
    memset(late_hist, 0, sizeof late_hist);
    late_max_ns = late_n = 0;
    late_sum_ns = 0;
    for (int p = 0; p < nports; p++)
        ports[p].rx = ports[p].tx = ports[p].tx_err = ports[p].bytes_rx = 0;
}

/* ------------------------------------------------------------ set-up */
static void open_port(int i, int home_ns) {
    char path[128];
    snprintf(path, sizeof path, "/run/netns/%.63s", ports[i].ns);
    int nsfd = open(path, O_RDONLY | O_CLOEXEC);
    if (nsfd < 0) {
        fprintf(stderr, "delayline: no network namespace '%s' (%s)\n", ports[i].ns, strerror(errno));
        exit(2);
    }
    if (setns(nsfd, CLONE_NEWNET) < 0)
        die("setns");
    close(nsfd);
    int fd = open("/dev/net/tun", O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0)
        die("open /dev/net/tun");
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    ifr.ifr_flags = IFF_TAP | IFF_NO_PI;
    strncpy(ifr.ifr_name, ports[i].ifname, IFNAMSIZ - 1);
    if (ioctl(fd, TUNSETIFF, &ifr) < 0) {
        fprintf(stderr, "delayline: cannot make TAP %s in %s: %s\n", ports[i].ifname, ports[i].ns,
                strerror(errno));
        exit(1);
    }
    ports[i].fd = fd;
    if (setns(home_ns, CLONE_NEWNET) < 0)
        die("setns back");
}

static double parse_num(const char *opt, const char *v, double lo, double hi) {
    char *end;
    errno = 0;
    double x = strtod(v, &end);
    if (errno || end == v || *end || !(x >= lo && x <= hi)) {
        fprintf(stderr, "delayline: %s must be a number in [%g, %g], not '%s'\n", opt, lo, hi, v);
        exit(2);
    }
    return x;
}

static void usage(void) {
    fprintf(stderr,
            "usage: delayline [--delay-us D] [--jitter-us J] [--jitter uniform|normal]\n"
            "                 [--keep-order] [--loss P] [--seed S] [--queue N] [--prio 1-99]\n"
            "                 [--require-rt] NETNS:IFNAME NETNS:IFNAME [...]\n");
    exit(2);
}

int main(int argc, char **argv) {
    uint64_t queue = 8192;
    int i;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strncmp(a, "--", 2) != 0)
            break;
        if (!strcmp(a, "--keep-order")) { opt_keep_order = 1; continue; }
        if (!strcmp(a, "--require-rt")) { opt_require_rt = 1; continue; }
        if (!v)
            usage();
        if (!strcmp(a, "--delay-us"))
            opt_delay_ns = (uint64_t)(parse_num(a, v, 0, 10e6) * 1e3);
        else if (!strcmp(a, "--jitter-us"))
            opt_jitter_ns = (uint64_t)(parse_num(a, v, 0, 10e6) * 1e3);
        else if (!strcmp(a, "--loss"))
            opt_loss = parse_num(a, v, 0, 1);
        else if (!strcmp(a, "--seed"))
            opt_seed = (uint64_t)parse_num(a, v, 0, 9007199254740992.0);
        else if (!strcmp(a, "--queue"))
            queue = (uint64_t)parse_num(a, v, 16, 1 << 20);
        else if (!strcmp(a, "--prio"))
            opt_prio = (int)parse_num(a, v, 1, 99);
        else if (!strcmp(a, "--jitter")) {
            if (!strcmp(v, "normal")) opt_normal = 1;
            else if (strcmp(v, "uniform")) {
                fprintf(stderr, "delayline: --jitter must be uniform or normal, not '%s'\n", v);
                exit(2);
            }
        } else {
            fprintf(stderr, "delayline: unknown option %s\n", a);
            usage();
        }
        i++;
    }
    for (; i < argc; i++) {
        if (nports == MAX_PORTS) {
            fprintf(stderr, "delayline: at most %d ports\n", MAX_PORTS);
            exit(2);
        }
        const char *colon = strchr(argv[i], ':');
        size_t nl = colon ? (size_t)(colon - argv[i]) : 0;
        if (!colon || nl == 0 || nl >= sizeof ports[0].ns || strlen(colon + 1) == 0
            || strlen(colon + 1) >= IFNAMSIZ || strchr(argv[i], '/')) {
            fprintf(stderr, "delayline: a port is NETNS:IFNAME (interface name below %d "
                    "characters), not '%s'\n", IFNAMSIZ, argv[i]);
            exit(2);
        }
        memcpy(ports[nports].ns, argv[i], nl);
        strcpy(ports[nports].ifname, colon + 1);
        nports++;
    }
    if (nports < 2)
        usage();

    /* die with the parent that set us up (the bench), and never outlive it */
    pid_t parent = getppid();
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent)
        return 0;

    sigset_t block, none;
    sigemptyset(&block);
    sigaddset(&block, SIGTERM);
    sigaddset(&block, SIGINT);
    sigaddset(&block, SIGHUP);
    sigaddset(&block, SIGUSR1);
    sigprocmask(SIG_BLOCK, &block, NULL);
    sigemptyset(&none);
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
    sigaction(SIGUSR1, &sa, NULL);

    qcap = (uint32_t)queue;
    pool = calloc(qcap, sizeof *pool);
    heap = calloc(qcap, sizeof *heap);
    free_list = calloc(qcap, sizeof *free_list);
    if (!pool || !heap || !free_list)
        die("calloc");
    for (uint32_t s = 0; s < qcap; s++)
        free_list[s] = qcap - 1 - s;
    free_n = qcap;

    int home = open("/proc/self/ns/net", O_RDONLY | O_CLOEXEC);
    if (home < 0)
        die("open /proc/self/ns/net");
    for (int p = 0; p < nports; p++)
        open_port(p, home);
    close(home);

    struct sched_param sp = {.sched_priority = opt_prio};
    rt_ok = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    if (!rt_ok) {
        fprintf(stderr, "delayline: no real-time priority (%s): timing will suffer on a busy "
                "machine\n", strerror(errno));
        if (opt_require_rt)
            return 1;
    }
    prctl(PR_SET_TIMERSLACK, 1UL);
    if (mlockall(MCL_CURRENT | MCL_FUTURE) < 0)
        fprintf(stderr, "delayline: memory not locked (%s)\n", strerror(errno));
    /* touch the pool once so that no frame pays for a first page fault */
    memset(pool, 0, (size_t)qcap * sizeof *pool);

    printf("ready\n");
    fflush(stdout);

    struct pollfd pfd[MAX_PORTS];
    for (int p = 0; p < nports; p++) {
        pfd[p].fd = ports[p].fd;
        pfd[p].events = POLLIN;
    }
    while (!stop_flag) {
        send_due();
        struct timespec ts, *tsp = NULL;
        if (heap_n > 0) {
            uint64_t t = now_ns(), due = pool[heap[0]].due;
            uint64_t wait = due > t ? due - t : 0;
            ts.tv_sec = (time_t)(wait / 1000000000ull);
            ts.tv_nsec = (long)(wait % 1000000000ull);
            tsp = &ts;
        }
        int r = ppoll(pfd, (nfds_t)nports, tsp, &none);
        if (r < 0 && errno != EINTR)
            die("ppoll");
        if (report_flag) {
            report_flag = 0;
            report();
        }
        if (r > 0) {
            int open_ports = 0;
            for (int p = 0; p < nports; p++) {
                if (pfd[p].revents & POLLIN)
                    read_port(p);
                if (pfd[p].revents & (POLLERR | POLLHUP | POLLNVAL)) {
                    /* the namespace or the device went away: never poll it again (a
                     * port that keeps reporting an error would spin a real-time loop) */
                    fprintf(stderr, "delayline: port %s:%s is gone\n", ports[p].ns,
                            ports[p].ifname);
                    pfd[p].fd = -1;
                }
                open_ports += pfd[p].fd >= 0;
            }
            if (open_ports < 2)
                break;
        }
    }
    report();
    return 0;
}
